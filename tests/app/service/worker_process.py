"""``scanhd worker`` in its own process on a test's database and data dir, for what only a real
worker shows: a process killed outright mid-retrain, two workers on one queue."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from tests.processes import stop

START_TIMEOUT_S = 120
"""The worker loads the encoder before its loops start; a busy 2-core machine is slow."""
ROOT = Path(__file__).resolve().parents[3]
NO_AUTOMATIC_RETRAIN = {"retrain_after_samples": 0}
"""Settings of a worker that queues no retrain of its own: the samples a test adds before it
starts would otherwise have it queue one on its first poll, racing the test's own request for
one (409 when the worker is first, as on a slow run)."""


def launch_worker(
    url: str, data_dir: Path, log_path: Path, **settings: object
) -> subprocess.Popen[bytes]:
    """A ``scanhd worker`` on ``url`` and ``data_dir`` with ``SCANHD_<NAME>`` settings, logging
    to ``log_path``, just launched."""
    environment = {
        **os.environ,
        "SCANHD_DATABASE_URL": url,
        "SCANHD_DATA_DIR": str(data_dir),
        **{f"SCANHD_{name.upper()}": str(value) for name, value in settings.items()},
    }
    environment.pop("PROMETHEUS_MULTIPROC_DIR", None)
    with log_path.open("ab") as log:
        process = subprocess.Popen(
            [sys.executable, "-m", "app.cli.main", "worker"],
            cwd=ROOT,
            env=environment,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    return process


def start_worker(
    url: str, data_dir: Path, log_path: Path, **settings: object
) -> subprocess.Popen[bytes]:
    """:func:`launch_worker`, returned once the worker's loops run (its log says so)."""
    process = launch_worker(url, data_dir, log_path, **settings)
    deadline = time.monotonic() + START_TIMEOUT_S
    while b'"worker running"' not in log_path.read_bytes().split(b"worker stopped")[-1]:
        assert process.poll() is None, log_path.read_text(encoding="utf-8")
        assert time.monotonic() < deadline, f"the worker did not start in {START_TIMEOUT_S} s"
        time.sleep(0.2)
    return process


@contextmanager
def working(url: str, data_dir: Path, log_path: Path, **settings: object) -> Iterator[None]:
    """One ``scanhd worker`` for the block, stopped (SIGTERM) after it."""
    process = start_worker(url, data_dir, log_path, **settings)
    try:
        yield
    finally:
        stop(process)
