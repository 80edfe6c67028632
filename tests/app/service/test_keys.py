import hashlib
import os
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from sqlalchemy import select

from app.cli.main import EXIT_BROKEN_PIPE, main
from flywheel.errors import AuthenticationError
from flywheel.store.database import (
    UPGRADE_HINT,
    ensure_at_head,
    make_engine,
    session_factory,
    sqlite_url,
)
from flywheel.store.keys import authenticate, revoke_key
from flywheel.store.models import ApiKey
from tests.app.service.conftest import Service
from tests.app.service.errors import assert_error

PROTECTED = [
    ("post", "/v1/recommend"),
    ("post", "/v1/feedback"),
    ("get", "/v1/recommendations/abc"),
    ("get", "/v1/models"),
    ("post", "/v1/models/abc/activate"),
]


@pytest.mark.parametrize(("method", "path"), PROTECTED)
def test_no_key_or_a_bad_key_is_401(service: Service, method: str, path: str) -> None:
    for headers in ({}, {"X-API-Key": "shd_0000_nope"}, {"X-API-Key": service.keys["cell"] + "x"}):
        response = service.client.request(method, path, headers=headers)
        assert_error(response, 401, "unauthorized")
        assert response.headers["www-authenticate"] == "APIKey"


def test_a_revoked_key_is_401(service: Service, photo: bytes) -> None:
    assert service.recommend(photo, key="cell-b").status_code == 200
    with service.session() as session, session.begin():
        row = session.scalar(select(ApiKey).where(ApiKey.name == "cell-b"))
        assert row is not None
        prefix = row.prefix
    with service.session() as session, session.begin():
        revoke_key(session, prefix)
    assert service.recommend(photo, key="cell-b").status_code == 401


def test_a_key_of_the_wrong_role_is_403(service: Service, photo: bytes) -> None:
    response = service.recommend(photo, key="reviewer")
    assert_error(response, 403, "forbidden")
    assert service.client.get("/v1/models", headers=service.headers("cell")).status_code == 200
    assert service.recommend(photo, key="admin").status_code == 200


def test_keys_are_stored_hashed(service: Service, backend: str) -> None:
    with service.session() as session:
        rows = session.execute(select(ApiKey.__table__)).all()
    assert len(rows) == len(service.keys)
    stored = {row.name: row for row in rows}
    for name, plain in service.keys.items():
        assert stored[name].secret_sha256 == hashlib.sha256(plain.encode()).hexdigest()
        assert not any(plain in str(value) for row in rows for value in row)
        assert not any(plain.split("_", 2)[2] in str(value) for row in rows for value in row)
    if backend.startswith("sqlite"):
        database = Path(backend.removeprefix("sqlite:///")).read_bytes()
        assert not any(plain.encode() in database for plain in service.keys.values())


@pytest.fixture
def configured(monkeypatch: pytest.MonkeyPatch, blank_database: str, tmp_path: Path) -> str:
    monkeypatch.setenv("SCANHD_DATABASE_URL", blank_database)
    monkeypatch.setenv("SCANHD_DATA_DIR", str(tmp_path / "data"))
    return blank_database


def test_keys_through_the_cli(configured: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["keys", "list"]) == 1
    assert UPGRADE_HINT in capsys.readouterr().err
    assert main(["db", "upgrade"]) == 0
    assert "head" in capsys.readouterr().out
    assert main(["keys", "create", "--role", "cell", "--name", "line 3"]) == 0
    plain = capsys.readouterr().out.splitlines()[0]
    assert plain.startswith("shd_")
    engine = make_engine(configured)
    try:
        sessions = session_factory(engine)
        with sessions() as session:
            caller = authenticate(session, plain)
        assert (caller.name, caller.role) == ("line 3", "cell")
        assert main(["keys", "list"]) == 0
        listing = capsys.readouterr().out
        prefix = plain.split("_")[1]
        assert prefix in listing and "line 3" in listing and "active" in listing
        assert plain.split("_", 2)[2] not in listing
        assert main(["keys", "revoke", "line 3"]) == 0
        assert prefix in capsys.readouterr().out
        with sessions() as session, pytest.raises(AuthenticationError):
            authenticate(session, plain)
        assert main(["keys", "list"]) == 0
        assert "revoked" in capsys.readouterr().out
        assert main(["keys", "revoke", "line 3"]) == 1
        assert "does not exist" in capsys.readouterr().err
    finally:
        engine.dispose()


def test_cli_refuses_unknown_roles(configured: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["db", "upgrade"]) == 0
    with pytest.raises(SystemExit) as caught:
        main(["keys", "create", "--role", "root", "--name", "x"])
    assert caught.value.code == 2


def test_db_upgrade_creates_the_default_sqlite_file(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv("SCANHD_DATABASE_URL", raising=False)
    monkeypatch.setenv("SCANHD_DATA_DIR", str(tmp_path / "fresh"))
    assert main(["db", "upgrade"]) == 0
    assert (tmp_path / "fresh" / "scanhd.db").exists()
    engine = make_engine(sqlite_url(tmp_path / "fresh" / "scanhd.db"))
    try:
        ensure_at_head(engine)
    finally:
        engine.dispose()


@dataclass(frozen=True)
class Piped:
    """What the reader printed, scanhd's stderr and scanhd's exit status."""

    read: str
    errors: str
    status: int


def scanhd_piped(arguments: list[str], reader: str, tmp_path: Path, *, unbuffered: bool) -> Piped:
    """``scanhd ARGUMENTS | READER`` through bash, on the database of the environment."""
    stderr = tmp_path / "scanhd.err"
    scanhd = shlex.join([sys.executable, "-m", "app.cli.main", *arguments])
    script = f"{scanhd} 2>{shlex.quote(str(stderr))} | {reader}; exit ${{PIPESTATUS[0]}}"
    environment = {**os.environ, "PYTHONUNBUFFERED": "1" if unbuffered else ""}
    run = subprocess.run(
        ["bash", "-c", script], env=environment, capture_output=True, text=True, check=False
    )
    return Piped(run.stdout, stderr.read_text(encoding="utf-8"), run.returncode)


def test_a_key_printed_through_head_is_stored(configured: str, tmp_path: Path) -> None:
    assert main(["db", "upgrade"]) == 0
    engine = make_engine(configured)
    try:
        for run in range(5):  # a run lost its key 4 times out of 5 (the tester's count)
            name = f"piped {run}"
            create = ["keys", "create", "--role", "cell", "--name", name]
            piped = scanhd_piped(create, "head -1", tmp_path, unbuffered=True)
            assert piped.errors == "" and piped.status in (0, EXIT_BROKEN_PIPE), piped
            plain = piped.read.strip()
            with session_factory(engine)() as session:
                assert authenticate(session, plain).name == name
    finally:
        engine.dispose()


@pytest.mark.parametrize("unbuffered", [True, False], ids=["unbuffered", "buffered"])
def test_a_reader_gone_before_the_output_keeps_the_change(
    configured: str, tmp_path: Path, unbuffered: bool
) -> None:
    assert main(["db", "upgrade"]) == 0
    create = ["keys", "create", "--role", "cell", "--name", "unread"]
    created = scanhd_piped(create, "true", tmp_path, unbuffered=unbuffered)
    assert (created.status, created.errors) == (EXIT_BROKEN_PIPE, "")
    engine = make_engine(configured)
    try:
        with session_factory(engine)() as session:
            row = session.scalars(select(ApiKey).where(ApiKey.name == "unread")).one()
            assert row.revoked_at is None
        revoked = scanhd_piped(["keys", "revoke", "unread"], "true", tmp_path, unbuffered=True)
        assert (revoked.status, revoked.errors) == (EXIT_BROKEN_PIPE, "")
        with session_factory(engine)() as session:
            row = session.scalars(select(ApiKey).where(ApiKey.name == "unread")).one()
            assert row.revoked_at is not None
    finally:
        engine.dispose()
