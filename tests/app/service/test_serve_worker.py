"""``scanhd serve`` on one machine: one command serves and runs ``scanhd worker`` beside the web
workers, starts the worker again when it dies and stops it with the server."""

from __future__ import annotations

import os
import re
import signal
import time
from pathlib import Path
from typing import Any

from tests.app.service.conftest import Artifact, create_keys, register
from tests.app.service.server_process import ServerProcess, request, serving

STARTED = re.compile(r"worker process \[(\d+)\] started")


def worker_pids(server: ServerProcess) -> list[int]:
    return [
        int(found.group(1))
        for line in server.log_lines()
        if (found := STARTED.search(str(line.get("message", line.get("raw", "")))))
    ]


def wait_for(condition: Any, within_s: float, what: str) -> None:
    deadline = time.monotonic() + within_s
    while not condition():
        assert time.monotonic() < deadline, what
        time.sleep(0.2)


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie child of the stopped server is gone too
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False


def retrain(server: ServerProcess, admin: dict[str, str]) -> dict[str, Any]:
    """A retrain requested and waited for: an empty store has nothing to learn, so the worker
    ends it ``skipped``; nothing else ends a queued job."""
    status, job, _ = request(server.connection(), "POST", "/v1/models/retrain", headers=admin)
    assert status == 202, job
    assert isinstance(job, dict)
    deadline = time.monotonic() + 120
    while job["status"] in ("queued", "running"):
        assert time.monotonic() < deadline, job
        time.sleep(0.2)
        _, job, _ = request(
            server.connection(), "GET", f"/v1/models/retrain/{job['id']}", headers=admin
        )
        assert isinstance(job, dict)
    return job


def test_serve_runs_a_worker_restarts_it_when_killed_and_stops_it_with_itself(
    backend: str, tmp_path: Path, model: Artifact
) -> None:
    register(backend, model, active=model.version)
    admin = {"X-API-Key": create_keys(backend, ("admin", "ops"))["ops"]}
    with serving(backend, tmp_path / "data", tmp_path / "serve.log", run_worker="true") as server:
        wait_for(lambda: worker_pids(server), 30, "no worker process started")
        [first] = worker_pids(server)
        job = retrain(server, admin)
        assert job["status"] == "skipped", job  # run by the worker: the web workers run none

        os.kill(first, signal.SIGKILL)
        wait_for(lambda: len(worker_pids(server)) == 2, 30, "the dead worker was not replaced")
        second = worker_pids(server)[1]
        assert retrain(server, admin)["status"] == "skipped"
    assert not alive(second), "the worker outlived the server"
