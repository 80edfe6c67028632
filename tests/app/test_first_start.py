"""The first start of a service (what ``scanhd serve`` does before uvicorn) and the flywheel
commands on its store: import, export, retrain."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from app.bootstrap import prepare
from app.cli.main import main
from app.main import create_app
from app.settings import Settings
from flywheel.store import versions
from flywheel.store.database import make_engine, session_factory
from flywheel.store.models import ApiKey, Contribution, ReviewItem, Sample
from scanhd.dataset import read_dataset
from scanhd.profile import load_profile
from tests.app.conftest import LINE_SCANNER


@pytest.fixture
def service_dir(tmp_path: Path, small_world: Path, data_dir: Path) -> Path:
    """A fresh data dir whose small world and embedding cache are the suite's shared ones."""
    (tmp_path / "world").mkdir()
    (tmp_path / "world" / "small").symlink_to(small_world)
    (data_dir / "embeddings").mkdir(exist_ok=True)
    (tmp_path / "embeddings").symlink_to(data_dir / "embeddings")
    return tmp_path


@pytest.mark.slow
def test_first_start_trains_imports_and_creates_one_admin_key(
    service_dir: Path, small_world: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    settings = Settings(data_dir=service_dir, first_start_world="small")
    first = prepare(settings, progress=False)
    assert first.trained and first.admin_key is not None
    engine = make_engine(settings.resolved_database_url())
    with session_factory(engine)() as session:
        assert versions.active_version(session) == first.active_version
        statuses = dict(
            session.execute(select(Sample.status, func.count()).group_by(Sample.status)).all()
        )
        keys = {row.key for row in session.scalars(select(Sample))}
        holdout = {
            row.key for row in session.scalars(select(Sample).where(Sample.split == "holdout"))
        }
        learned = session.scalar(select(func.count()).select_from(Contribution))
        queued = session.scalar(select(func.count()).select_from(ReviewItem))
        reasons = [item.reasons for item in session.scalars(select(ReviewItem))]
        model = versions.get_version(session, first.active_version)
    engine.dispose()
    world = read_dataset(small_world, load_profile())
    assert sum(statuses.values()) == len(world)
    assert statuses.get("canonical", 0) + statuses.get("needs_review", 0) == len(world)
    assert queued == statuses.get("needs_review", 0)
    assert all(reason and not any(r["passed"] for r in reason) for reason in reasons)
    # 18 keys are too few for the object recogniser, so the small world queues many samples;
    # the default world's false-alarm rates are measured in tests/flywheel/checks.
    assert statuses["canonical"] > 0
    assert holdout and len(holdout) == round(0.1 * len(keys))
    assert model.samples == len(world) - 27 * len(holdout)
    assert learned == model.samples

    again = prepare(settings, progress=False)
    assert not again.trained and again.admin_key is None
    assert again.active_version == first.active_version
    engine = make_engine(settings.resolved_database_url())
    with session_factory(engine)() as session:
        assert session.scalar(select(func.count()).select_from(ApiKey)) == 1
    engine.dispose()

    monkeypatch.setenv("SCANHD_DATA_DIR", str(service_dir))
    export = service_dir / "export"
    assert main(["export", "--out", str(export)]) == 0
    exported = read_dataset(export, load_profile())
    assert len(exported) == statuses["canonical"]
    assert main(["export", "--out", str(export)]) == 1  # never over an existing export

    assert main(["retrain"]) == 0  # nothing new is canonical: the retrain is skipped
    engine = make_engine(settings.resolved_database_url())
    with session_factory(engine)() as session:
        assert len(versions.list_versions(session)) == 1
    engine.dispose()


def test_import_refuses_a_broken_manifest_and_stores_nothing(
    service_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("SCANHD_DATA_DIR", str(service_dir))
    assert main(["db", "upgrade"]) == 0
    broken = service_dir / "broken"
    broken.mkdir()
    (broken / "manifest.jsonl").write_text(json.dumps({"id": "x"}) + "\n")
    assert main(["import", "--data", str(broken), "--quiet"]) == 1
    assert "manifest.jsonl, line 1" in capsys.readouterr().err
    engine = make_engine(Settings(data_dir=service_dir).resolved_database_url())
    with session_factory(engine)() as session:
        assert session.scalar(select(func.count()).select_from(Sample)) == 0
    engine.dispose()


def test_a_profile_the_world_does_not_fit_starts_without_a_model(
    blank_database: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    settings = Settings(
        data_dir=tmp_path / "data", database_url=blank_database, profile=str(LINE_SCANNER)
    )
    prepared = prepare(settings, progress=False)
    assert prepared.active_version is None and not prepared.trained
    assert prepared.admin_key is not None
    assert "set SCANHD_FIRST_START_DATA" in capsys.readouterr().err
    assert not (tmp_path / "data" / "world").exists()  # no world generated for nothing
    engine = make_engine(blank_database)
    with session_factory(engine)() as session:
        assert versions.list_versions(session) == []
    engine.dispose()
    with TestClient(create_app(settings)) as client:  # the service starts, unready
        ready = client.get("/readyz")
    assert ready.status_code == 503, ready.text
    assert ready.json()["error"]["code"] == "model_unavailable"


@pytest.mark.slow
def test_first_start_trains_on_the_configured_data_in_the_configured_profile(
    service_dir: Path, line_scanner_world: Path
) -> None:
    settings = Settings(
        data_dir=service_dir, profile=str(LINE_SCANNER), first_start_data=line_scanner_world
    )
    prepared = prepare(settings, progress=False)
    assert prepared.trained and prepared.active_version is not None
    assert not (service_dir / "world" / "default").exists()
    engine = make_engine(settings.resolved_database_url())
    with session_factory(engine)() as session:
        model = versions.get_version(session, prepared.active_version)
        provenance = dict(
            session.execute(
                select(Sample.provenance, func.count()).group_by(Sample.provenance)
            ).all()
        )
    engine.dispose()
    assert model.profile_name == load_profile(LINE_SCANNER).name
    assert provenance == {
        "import": len(read_dataset(line_scanner_world, load_profile(LINE_SCANNER)))
    }
