"""Commands that need no model start without the machine-learning libraries (seconds each)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

HEAVY = ("torch", "sentence_transformers", "open_clip", "sklearn", "matplotlib")
PROGRAM = """
import json, sys
from app.cli.main import main
statuses = []
for argv in json.loads(sys.argv[1]):
    try:
        statuses.append(main(argv))
    except SystemExit as exit:  # --help
        statuses.append(exit.code)
heavy = [name for name in json.loads(sys.argv[2]) if name in sys.modules]
print(json.dumps({"statuses": statuses, "imported": heavy}))
"""


def test_help_keys_db_and_a_refused_import_load_no_machine_learning_library(
    blank_database: str, tmp_path: Path
) -> None:
    bad = tmp_path / "annotations.json"
    bad.write_text('[{"data": {}}]')
    commands = [
        ["--help"],
        ["db", "upgrade"],
        ["keys", "create", "--role", "admin", "--name", "ops"],
        ["keys", "list"],
        ["labelstudio", "import", str(bad)],
    ]
    environment = {
        **os.environ,
        "SCANHD_DATABASE_URL": blank_database,
        "SCANHD_DATA_DIR": str(tmp_path),
    }
    done = subprocess.run(
        [sys.executable, "-c", PROGRAM, json.dumps(commands), json.dumps(HEAVY)],
        env=environment,
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    outcome = json.loads(done.stdout.splitlines()[-1])
    assert outcome["statuses"] == [0, 0, 0, 0, 1], done.stderr
    assert "data.export_id is missing" in done.stderr
    assert outcome["imported"] == []
