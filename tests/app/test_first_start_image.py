"""What the Docker image's first start relies on: a model baked at build time and imported in
seconds, a data directory it cannot write named in one line, and a health check that follows
the configured host and port."""

from __future__ import annotations

import ctypes
import http.server
import os
import subprocess
import sys
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import func, select

from app.bootstrap import bake, prepare
from app.cli.main import main
from app.photo_storage import build_photo_store
from app.settings import Settings
from flywheel.errors import AuthenticationError
from flywheel.store import keys, versions
from flywheel.store.database import make_engine, session_factory, transaction
from flywheel.store.models import Sample
from flywheel.store.photo_links import PhotoSigner
from scanhd.dataset import read_dataset
from scanhd.profile import load_profile
from tests.conftest import BACKENDS
from tests.postgres import PostgresServer

REPOSITORY = Path(__file__).resolve().parents[2]
NOBODY = 65534
PR_CAPBSET_DROP = 24


@pytest.fixture(scope="module")
def bundle(
    tmp_path_factory: pytest.TempPathFactory, small_world: Path, data_dir: Path
) -> tuple[Path, str]:
    """A bundle baked on the suite's small world (its embeddings shared with the suite's cache)."""
    root = tmp_path_factory.mktemp("bundle")
    (root / "world").mkdir()
    (root / "world" / "small").symlink_to(small_world)
    (data_dir / "embeddings").mkdir(exist_ok=True)
    (root / "embeddings").symlink_to(data_dir / "embeddings")
    model = bake(Settings(data_dir=root, first_start_world="small"), root, progress=False)
    return root, model.version


def _versions_and_samples(url: str) -> tuple[list[str], int]:
    engine = make_engine(url)
    with session_factory(engine)() as session:
        listed = [row.version for row in versions.list_versions(session)]
        count = session.scalar(select(func.count()).select_from(Sample)) or 0
    engine.dispose()
    return listed, count


@pytest.mark.slow
def test_first_start_imports_the_baked_model_and_world_without_training(
    bundle: tuple[Path, str],
    blank_database: str,
    tmp_path: Path,
    small_world: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    root, baked_version = bundle
    settings = Settings(
        data_dir=tmp_path / "data",
        database_url=blank_database,
        first_start_world="small",
        first_start_bundle=root,
    )
    prepared = prepare(settings, progress=False)
    assert prepared.trained and prepared.admin_key is not None
    assert prepared.active_version == baked_version
    assert f"importing the baked model {baked_version}" in capsys.readouterr().err
    listed, samples = _versions_and_samples(blank_database)
    assert listed == [baked_version]
    assert samples == len(read_dataset(small_world, load_profile()))
    assert not (tmp_path / "data" / "world").exists()  # the world is read from the bundle


@pytest.mark.slow
@pytest.mark.parametrize("backend_name", BACKENDS)
def test_first_starts_from_one_bundle_share_its_store_but_never_its_key_or_photo_secret(
    backend_name: str,
    bundle: tuple[Path, str],
    tmp_path: Path,
    small_world: Path,
    request: pytest.FixtureRequest,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """On SQLite the bundle's ready store is copied; on PostgreSQL its world is imported."""
    root, baked_version = bundle
    world_size = len(read_dataset(small_world, load_profile()))
    starts = []
    for plant in ("a", "b"):
        database_url = None
        if backend_name == "postgresql":
            server: PostgresServer = request.getfixturevalue("postgres")
            database_url = server.create_database()
        settings = Settings(
            data_dir=tmp_path / plant,
            database_url=database_url,
            first_start_world="small",
            first_start_bundle=root,
        )
        prepared = prepare(settings, progress=False)
        assert prepared.active_version == baked_version and prepared.admin_key is not None
        url = settings.resolved_database_url()
        assert _versions_and_samples(url) == ([baked_version], world_size)
        engine = make_engine(url)
        photos = build_photo_store(settings, engine)
        with transaction(session_factory(engine)) as session:
            sample = session.scalars(select(Sample).limit(1)).one()
            data, media_type = photos.read(session, sample.photo_sha256)
            assert media_type == "image/jpeg" and data.startswith(b"\xff\xd8")
            assert keys.authenticate(session, prepared.admin_key).role == "admin"
            signer = PhotoSigner.for_service(session, None)
        engine.dispose()
        starts.append((settings, prepared.admin_key, signer))
    copied = "copying the baked store" in capsys.readouterr().err
    assert copied == (backend_name == "sqlite")
    (first, first_key, first_signer), (_, second_key, second_signer) = starts
    assert first_key != second_key and first_signer.secret != second_signer.secret
    engine = make_engine(first.resolved_database_url())
    with session_factory(engine)() as session, pytest.raises(AuthenticationError):
        keys.authenticate(session, second_key)
    engine.dispose()


@pytest.mark.slow
def test_train_on_start_trains_although_a_baked_model_is_there(
    bundle: tuple[Path, str], tmp_path: Path
) -> None:
    root, baked_version = bundle
    settings = Settings(
        data_dir=tmp_path / "data",
        first_start_world="small",
        first_start_bundle=root,
        train_on_start=True,
    )
    prepared = prepare(settings, progress=False)
    listed, _ = _versions_and_samples(settings.resolved_database_url())
    assert listed == [prepared.active_version] and prepared.active_version != baked_version


def test_serve_on_a_data_directory_it_cannot_write_stops_with_one_line() -> None:
    with tempfile.TemporaryDirectory() as scratch:
        os.chmod(scratch, 0o755)
        data = Path(scratch) / "data"
        data.mkdir(mode=0o755)
        if os.geteuid() == 0:
            # Root writes anywhere; without the capabilities that let it, it is an owner like
            # any other, and the directory is nobody's.
            os.chown(data, NOBODY, NOBODY)
            preexec = _drop_root_file_capabilities
        else:
            data.chmod(0o555)
            preexec = None
        uid = os.getuid()
        env = {
            **os.environ,
            "SCANHD_DATA_DIR": str(data),
            "HOME": scratch,
            "PYTHONDONTWRITEBYTECODE": "1",
        }
        env.pop("SCANHD_DATABASE_URL", None)
        result = subprocess.run(
            [
                sys.executable,
                "-c",
                "from app.cli.main import main; raise SystemExit(main())",
                "serve",
            ],
            cwd=REPOSITORY,
            env=env,
            preexec_fn=preexec,
            capture_output=True,
            text=True,
            timeout=120,
        )
        data.chmod(0o755)
    assert result.returncode == 1
    assert result.stderr.splitlines() == [
        f"scanhd: error: data directory {data} is not writable by uid {uid} (Permission "
        f"denied); give it to that user, e.g. chown -R {uid} {data}"
    ]


def _drop_root_file_capabilities() -> None:
    """Drop CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH and CAP_FOWNER from the bounding set, so the
    program this child runs as root has them neither."""
    libc = ctypes.CDLL(None, use_errno=True)
    for capability in (1, 2, 3):
        if libc.prctl(PR_CAPBSET_DROP, capability, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


class _Readiness(http.server.BaseHTTPRequestHandler):
    status = 200

    def do_GET(self) -> None:
        self.send_response(self.status if self.path == "/readyz" else 404)
        self.end_headers()

    def log_message(self, *args: object) -> None:
        pass


@pytest.fixture
def readiness() -> Iterator[type[_Readiness]]:
    """A stand-in for the service's /readyz on a free loopback port (the health check's peer)."""
    handler = type("Handler", (_Readiness,), {})
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    handler.port = server.server_address[1]  # type: ignore[attr-defined]
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield handler
    server.shutdown()
    server.server_close()


def test_healthcheck_probes_the_configured_port_on_loopback_for_a_wildcard_host(
    readiness: type[_Readiness],
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    port = readiness.port  # type: ignore[attr-defined]
    monkeypatch.setenv("SCANHD_HOST", "0.0.0.0")
    monkeypatch.setenv("SCANHD_PORT", str(port))
    assert main(["healthcheck"]) == 0
    readiness.status = 503
    assert main(["healthcheck"]) == 1
    assert f"http://127.0.0.1:{port}/readyz: answered 503" in capsys.readouterr().err


def test_the_image_healthcheck_reads_host_and_port_from_the_environment(
    readiness: type[_Readiness],
) -> None:
    port = readiness.port  # type: ignore[attr-defined]
    env = {**os.environ, "SCANHD_HOST": "0.0.0.0", "SCANHD_PORT": str(port)}

    def healthcheck() -> subprocess.CompletedProcess[str]:
        command = [sys.executable, "-m", "app.healthcheck"]
        return subprocess.run(command, cwd=REPOSITORY, env=env, capture_output=True, text=True)

    assert healthcheck().returncode == 0
    readiness.status = 503
    refused = healthcheck()
    assert refused.returncode == 1
    assert refused.stderr.strip() == f"http://127.0.0.1:{port}/readyz: answered 503"
