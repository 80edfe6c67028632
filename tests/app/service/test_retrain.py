"""The retrain endpoints queue jobs that ``scanhd worker`` runs; the web workers serve the result.

The active model was trained outside the flywheel, so a retrain from it is a full fit.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from app.worker import loop as worker_loop
from flywheel.store.database import transaction, upgrade
from tests import canonical
from tests.app.service.conftest import (
    Artifact,
    Service,
    register,
    role_keys,
    running,
    worker_beside,
)
from tests.app.service.worker_process import NO_AUTOMATIC_RETRAIN, ROOT, start_worker, working
from tests.postgres import PostgresServer
from tests.processes import stop

HEARTBEAT_S, TAKEOVER_S = 0.25, 2.0
LONG_POLL_S = 120.0
"""The worker's poll in a test that only a notification can wake it in time for."""
WOKEN_WITHIN_S = 20.0
ALWAYS_PROMOTED = {"retrain_tolerance_points": 100}
"""A candidate's held-out answers may drop by anything: the tests need a promotion to follow."""


def wait_for(service: Service, job: dict[str, Any], within_s: float = 120) -> dict[str, Any]:
    """The job once it ended (neither queued nor running)."""
    deadline = time.monotonic() + within_s
    while job["status"] in ("queued", "running"):
        assert time.monotonic() < deadline, job
        time.sleep(0.2)
        job = service.client.get(
            f"/v1/models/retrain/{job['id']}", headers=service.headers("admin")
        ).json()
    return job


def add_canonical_samples(service: Service, photo: bytes) -> None:
    """Two canonical training samples of one photo, under keys of their own."""
    with transaction(service.state.sessions) as session:
        canonical.add_canonical_samples(session, service.state.photos, [photo, photo])


def post_retrain(service: Service, key: str = "admin") -> httpx.Response:
    return service.client.post("/v1/models/retrain", headers=service.headers(key))


def test_a_retrain_from_a_version_trained_elsewhere_is_full(service: Service, photo: bytes) -> None:
    add_canonical_samples(service, photo)
    assert post_retrain(service, "reviewer").status_code == 403
    started = post_retrain(service)
    assert started.status_code == 202, started.text
    assert started.json()["status"] == "queued"  # the web worker runs nothing itself
    refused = post_retrain(service)
    assert refused.status_code == 409, refused.text
    assert refused.json()["error"]["code"] == "conflict"
    assert "queued" in refused.json()["error"]["message"]
    with worker_beside(service):
        job = wait_for(service, started.json())
    # The registered model recorded no samples, so learning the store on top of it would
    # count what it may already have learned: the retrain ran as a full fit.
    assert job["kind"] == "full"
    assert job["status"] in ("promoted", "rejected"), job
    assert job["report"]["changes"]["learned"] == 2
    listed = service.client.get("/v1/models/retrain", headers=service.headers("admin")).json()
    assert listed["data"][0]["id"] == job["id"]


def test_of_two_retrain_requests_at_once_one_is_queued_and_one_refused(service: Service) -> None:
    barrier = threading.Barrier(2)
    answers: list[httpx.Response] = []

    def request() -> None:
        barrier.wait()
        answers.append(post_retrain(service))

    threads = [threading.Thread(target=request) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sorted(answer.status_code for answer in answers) == [202, 409], answers
    accepted = next(answer for answer in answers if answer.status_code == 202)
    assert accepted.json()["status"] == "queued"
    listed = service.client.get("/v1/models/retrain", headers=service.headers("admin")).json()
    assert [job["id"] for job in listed["data"]] == [accepted.json()["id"]]


def test_on_postgresql_a_queued_retrain_wakes_the_worker_long_before_its_poll(
    postgres: PostgresServer,
    tmp_path: Path,
    model: Artifact,
    photo: bytes,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(worker_loop, "POLL_S", LONG_POLL_S)
    url = postgres.create_database()
    upgrade(url)
    register(url, model, active=model.version)
    with running(url, tmp_path / "data", role_keys(url)) as service:
        add_canonical_samples(service, photo)
        with worker_beside(service):
            time.sleep(0.5)  # the loops are waiting
            started = post_retrain(service)
            assert started.status_code == 202, started.text
            job_url = f"/v1/models/retrain/{started.json()['id']}"
            deadline = time.monotonic() + WOKEN_WITHIN_S
            job = started.json()
            while job["status"] == "queued" and time.monotonic() < deadline:
                time.sleep(0.05)
                job = service.client.get(job_url, headers=service.headers("admin")).json()
            assert job["status"] != "queued", "the worker slept through the queued job"
            assert wait_for(service, job)["status"] in ("promoted", "rejected")


def test_scanhd_worker_runs_a_queued_retrain_and_the_web_serves_its_model(
    backend: str, tmp_path: Path, model: Artifact, photo: bytes
) -> None:
    register(backend, model, active=model.version)
    data_dir = tmp_path / "data"
    with running(backend, data_dir, role_keys(backend), model_poll_seconds=0.2) as service:
        add_canonical_samples(service, photo)
        with working(
            backend,
            data_dir,
            tmp_path / "worker.log",
            **ALWAYS_PROMOTED,
            **NO_AUTOMATIC_RETRAIN,
        ):
            started = post_retrain(service)
            assert started.status_code == 202, started.text
            job = wait_for(service, started.json())
            assert job["status"] == "promoted", job
            deadline = time.monotonic() + 5
            while service.client.get("/readyz").json()["model_version"] != job["candidate_version"]:
                assert time.monotonic() < deadline, "the web worker did not follow the promotion"
                time.sleep(0.1)
        assert service.state.registry.current.version == job["candidate_version"]


@pytest.fixture
def quick_takeover(backend: str, tmp_path: Path, model: Artifact) -> Iterator[Service]:
    """A service with a short retrain heartbeat and takeover time and no automatic retrain."""
    register(backend, model, active=model.version)
    with running(
        backend,
        tmp_path / "data",
        role_keys(backend),
        retrain_after_samples=0,
        retrain_heartbeat_seconds=HEARTBEAT_S,
        retrain_takeover_seconds=TAKEOVER_S,
    ) as started:
        yield started


def start_doomed_worker(service: Service) -> tuple[subprocess.Popen[str], str]:
    """A process of its own that claims the queued retrain as a worker does; -> its job id."""
    settings = service.state.settings
    environment = {
        **os.environ,
        "SCANHD_DATABASE_URL": settings.resolved_database_url(),
        "SCANHD_DATA_DIR": str(settings.data_dir),
        "SCANHD_RETRAIN_HEARTBEAT_SECONDS": str(HEARTBEAT_S),
        "SCANHD_RETRAIN_TAKEOVER_SECONDS": str(TAKEOVER_S),
    }
    process = subprocess.Popen(
        [sys.executable, "-m", "tests.app.service.retrain_process"],
        cwd=ROOT,
        env=environment,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert process.stdout is not None
    job_id = process.stdout.readline().strip()
    assert job_id, f"the doomed worker claimed nothing ({process.poll()})"
    return process, job_id


def test_a_worker_killed_mid_retrain_has_its_job_retried_by_the_next(
    quick_takeover: Service, photo: bytes, tmp_path: Path
) -> None:
    service = quick_takeover
    admin = service.headers("admin")
    add_canonical_samples(service, photo)
    queued = post_retrain(service)
    assert queued.status_code == 202, queued.text
    process, doomed = start_doomed_worker(service)
    assert doomed == queued.json()["id"]
    settings = service.state.settings
    worker = start_worker(
        settings.resolved_database_url(),
        settings.data_dir,
        tmp_path / "worker.log",
        retrain_heartbeat_seconds=HEARTBEAT_S,
        retrain_takeover_seconds=TAKEOVER_S,
        **ALWAYS_PROMOTED,
        **NO_AUTOMATIC_RETRAIN,
    )
    try:
        # While the doomed worker's heartbeat beats, the other worker runs nothing.
        time.sleep(2 * TAKEOVER_S)
        listed = service.client.get("/v1/models/retrain", headers=admin).json()["data"]
        assert [(row["id"], row["status"]) for row in listed] == [(doomed, "running")]
        refused = post_retrain(service)
        assert refused.status_code == 409, refused.text

        process.kill()  # SIGKILL: no cleanup runs
        process.wait()
        killed_at = time.monotonic()
        deadline = killed_at + TAKEOVER_S + 10
        while (retry_id := _job(service, doomed)["report"].get("retried_by")) is None:
            assert time.monotonic() < deadline, _job(service, doomed)
            time.sleep(0.1)
        retry = wait_for(service, _job(service, retry_id))
    finally:
        process.kill()
        stop(worker)
    assert retry["status"] == "promoted", retry
    assert (retry["retries"], retry["kind"], retry["started_by"]) == (doomed, "full", "admin")
    abandoned = _job(service, doomed)
    assert abandoned["status"] == "abandoned"
    assert abandoned["finished_at"] is not None
    assert abandoned["report"]["abandoned"]["at"]
    assert "heartbeat" in abandoned["report"]["abandoned"]["reason"]
    listed = service.client.get("/v1/models/retrain", headers=admin).json()["data"]
    assert [(row["id"], row["status"]) for row in listed] == [
        (retry["id"], "promoted"),
        (doomed, "abandoned"),
    ]
    # The promoted retry is served by the web worker (it follows the registry's poll).
    deadline = time.monotonic() + 5
    while service.client.get("/readyz").json()["model_version"] != retry["candidate_version"]:
        assert time.monotonic() < deadline
        time.sleep(0.1)


def _job(service: Service, job_id: str) -> dict[str, Any]:
    answer = service.client.get(f"/v1/models/retrain/{job_id}", headers=service.headers("admin"))
    assert answer.status_code == 200, answer.text
    job: dict[str, Any] = answer.json()
    return job
