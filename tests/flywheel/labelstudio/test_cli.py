"""``scanhd labelstudio export`` and ``import`` on the configured database."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from sqlalchemy.orm import Session, sessionmaker

from app.cli.main import main
from flywheel.review.store_checks import StoreChecker
from tests.flywheel.labelstudio.conftest import Queue, annotated, choice, snapshot


def test_export_then_import_through_the_command_line(
    backend: str,
    sessions: sessionmaker[Session],
    review_queue: Queue,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setenv("SCANHD_DATABASE_URL", backend)
    monkeypatch.setenv("SCANHD_DATA_DIR", str(tmp_path))
    tasks_path, config_path = tmp_path / "ls" / "tasks.json", tmp_path / "ls" / "config.xml"
    arguments = ["--out", str(tasks_path), "--config", str(config_path), "--limit", "2"]
    prefix = ["--photos-url-prefix", "https://scanhd.plant/"]
    assert main(["labelstudio", "export", *arguments, *prefix]) == 0
    assert "2 of 3 queue items" in capsys.readouterr().out
    tasks = json.loads(tasks_path.read_text())
    assert tasks[0]["data"]["photo"].startswith("https://scanhd.plant/v1/samples/")
    assert config_path.read_text().startswith("<View>")

    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps([annotated(tasks[0], [choice("decision", "maybe")])]))
    before = snapshot(sessions)
    assert main(["labelstudio", "import", str(broken)]) == 1
    assert "scanhd: error: task #1" in capsys.readouterr().err
    assert snapshot(sessions) == before

    done = tmp_path / "done.json"
    done.write_text(json.dumps([annotated(task, [choice("decision", "reject")]) for task in tasks]))
    assert main(["labelstudio", "import", str(done), "--reviewer", "lead"]) == 0
    assert "imported 2 verdicts" in capsys.readouterr().out
    assert snapshot(sessions)["verdicts"] == {"reject": 2}


def test_a_bad_file_is_refused_before_the_checks_are_fitted(
    backend: str,
    review_queue: Queue,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    # Fitting the checks' reference reads every canonical sample (minutes on a real store);
    # only revisions need it, and a file that cannot be imported needs nothing.
    monkeypatch.setenv("SCANHD_DATABASE_URL", backend)
    monkeypatch.setenv("SCANHD_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("SCANHD_PHOTO_STORE", "directory")  # where the queue's photos are
    fits: list[bool] = []
    update_reference = StoreChecker.update_reference

    def counted(checker: StoreChecker) -> bool:
        fits.append(True)
        return update_reference(checker)

    monkeypatch.setattr(StoreChecker, "update_reference", counted)
    tasks_path = tmp_path / "tasks.json"
    assert main(["labelstudio", "export", "--out", str(tasks_path), "--limit", "2"]) == 0
    tasks = json.loads(tasks_path.read_text())
    keep = [list(task["predictions"][0]["result"]) for task in tasks]

    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps([annotated(tasks[0], [*keep[0], choice("decision", "maybe")])]))
    assert main(["labelstudio", "import", str(broken)]) == 1
    assert "decision 'maybe'" in capsys.readouterr().err
    assert fits == []

    accepted = tmp_path / "accepted.json"
    accepted.write_text(json.dumps([annotated(tasks[0], keep[0])]))
    assert main(["labelstudio", "import", str(accepted)]) == 0
    assert "imported 1 verdicts" in capsys.readouterr().out
    assert fits == []

    revised = tmp_path / "revised.json"
    changed = [
        choice("exposure_time", "120") if r["from_name"] == "exposure_time" else r for r in keep[1]
    ]
    revised.write_text(json.dumps([annotated(tasks[1], changed)]))
    assert main(["labelstudio", "import", str(revised)]) == 0
    assert "(1 revise)" in capsys.readouterr().out
    assert fits == [True]
