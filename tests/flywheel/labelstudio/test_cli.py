"""``scanhd labelstudio export`` and ``import`` on the configured database."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from sqlalchemy.orm import Session, sessionmaker

from app.cli import main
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
