"""How long a process takes to start: ``scanhd`` commands that need no model, and a web worker.

Each figure is the median of three fresh processes, in wall-clock seconds and in CPU seconds
(what it takes on a free core; the wall clock follows the machine's load). A web worker's start
is what the server's forkserver imports once before it forks workers
(:data:`app.server.WORKER_MODULES`: the application, then the encoders' libraries).
``python -m benchmarks.startup``.
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.figures import row, section
from flywheel.store.database import sqlite_url

RUNS = 3
WORKER_IMPORTS = """
import importlib
from app.server import WORKER_MODULES
for name in WORKER_MODULES:
    try:
        importlib.import_module(name)
    except ImportError:
        pass
"""


def timed(command: list[str], environment: dict[str, str]) -> tuple[float, float]:
    """The median wall-clock and CPU seconds of ``command`` over :data:`RUNS` fresh processes."""
    walls, cpus = [], []
    for _ in range(RUNS):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        started = time.perf_counter()
        subprocess.run(command, env=environment, capture_output=True, check=True)
        walls.append(time.perf_counter() - started)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return statistics.median(walls), statistics.median(cpus)


def main() -> None:
    section("Start: a fresh process, median of three")
    with tempfile.TemporaryDirectory() as temporary:
        root = Path(temporary)
        environment = {
            **os.environ,
            "SCANHD_DATABASE_URL": sqlite_url(root / "scanhd.db"),
            "SCANHD_DATA_DIR": str(root),
        }
        scanhd = [sys.executable, "-m", "app.cli.main"]
        subprocess.run([*scanhd, "db", "upgrade"], env=environment, capture_output=True, check=True)
        for name, arguments in (
            ("scanhd --help", ["--help"]),
            ("scanhd db upgrade (at the head already)", ["db", "upgrade"]),
            ("scanhd keys list", ["keys", "list"]),
        ):
            wall, cpu = timed([*scanhd, *arguments], environment)
            row(name, wall, "s")
            row("  its CPU time", cpu, "s")
        wall, cpu = timed([sys.executable, "-c", WORKER_IMPORTS], environment)
        row("a web worker's imports (the forkserver's)", wall, "s")
        row("  its CPU time", cpu, "s")


if __name__ == "__main__":
    main()
