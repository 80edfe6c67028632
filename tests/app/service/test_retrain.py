"""The retrain endpoints on a service whose active model was trained outside the flywheel."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from flywheel.store import samples
from flywheel.store.database import transaction
from flywheel.store.photos import PhotoStore
from tests.app.service.conftest import Artifact, Service, register, role_keys, running

ROOT = Path(__file__).resolve().parents[3]
HEARTBEAT_S, TAKEOVER_S = 0.25, 2.0


def wait_for(service: Service, job: dict[str, Any]) -> dict[str, Any]:
    deadline = time.monotonic() + 120
    while job["status"] == "running":
        assert time.monotonic() < deadline, job
        time.sleep(0.2)
        job = service.client.get(
            f"/v1/models/retrain/{job['id']}", headers=service.headers("admin")
        ).json()
    return job


def add_canonical_samples(service: Service, photo: bytes) -> None:
    """Two canonical training samples of one photo, under keys of their own."""
    with transaction(service.state.sessions) as session:
        sha256 = PhotoStore(service.data_dir / "photos").put(session, photo)
        for index in range(2):
            row = samples.add_sample(
                session,
                samples.SampleInput(
                    instruction="check the solder joints up close",
                    photo_sha256=sha256,
                    parameters={
                        "sampling_frequency": 1000,
                        "measurement_range_x": "quarter",
                        "exposure_time": 120,
                        "cmos_dynamic_range": 9,
                        "light_intensity": "normal",
                    },
                    provenance="import",
                    key=f"k{index}",
                ),
                actor="test",
                reason="test",
            )
            samples.set_status(session, row, "canonical", actor="test", reason="test")


def test_a_retrain_from_a_version_trained_elsewhere_is_full(service: Service, photo: bytes) -> None:
    add_canonical_samples(service, photo)
    assert (
        service.client.post("/v1/models/retrain", headers=service.headers("reviewer")).status_code
        == 403
    )
    started = service.client.post("/v1/models/retrain", headers=service.headers("admin"))
    assert started.status_code == 202, started.text
    job = wait_for(service, started.json())
    # The registered model recorded no samples, so learning the store on top of it would
    # count what it may already have learned: the retrain ran as a full fit.
    assert job["kind"] == "full"
    assert job["status"] in ("promoted", "rejected"), job
    assert job["report"]["changes"]["learned"] == 2
    listed = service.client.get("/v1/models/retrain", headers=service.headers("admin")).json()
    assert listed["data"][0]["id"] == job["id"]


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


def start_retrain_process(service: Service) -> tuple[subprocess.Popen[str], str]:
    """A process of its own that begins a retrain on the service's database; -> its job id."""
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
    assert job_id, f"the retrain process ended with {process.wait()}"
    return process, job_id


def test_a_killed_retrain_is_taken_over_once_its_heartbeat_stops(
    quick_takeover: Service, photo: bytes
) -> None:
    service = quick_takeover
    add_canonical_samples(service, photo)
    admin = service.headers("admin")
    process, doomed = start_retrain_process(service)
    try:
        # Alive, its heartbeat keeps the lease well past the takeover time.
        time.sleep(2 * TAKEOVER_S)
        refused = service.client.post("/v1/models/retrain", headers=admin)
        assert refused.status_code == 409, refused.text
    finally:
        process.kill()  # SIGKILL: no cleanup runs
        process.wait()
    assert (
        service.client.get(f"/v1/models/retrain/{doomed}", headers=admin).json()["status"]
        == "running"
    )

    time.sleep(TAKEOVER_S + HEARTBEAT_S)
    started = service.client.post("/v1/models/retrain", headers=admin)
    assert started.status_code == 202, started.text
    job = wait_for(service, started.json())
    assert job["status"] in ("promoted", "rejected"), job

    abandoned = service.client.get(f"/v1/models/retrain/{doomed}", headers=admin).json()
    assert abandoned["status"] == "abandoned"
    assert abandoned["finished_at"] is not None
    assert abandoned["report"]["abandoned"]["at"]
    assert "heartbeat" in abandoned["report"]["abandoned"]["reason"]
    assert job["id"] in abandoned["report"]["abandoned"]["reason"]
    listed = service.client.get("/v1/models/retrain", headers=admin).json()["data"]
    assert [(row["id"], row["status"]) for row in listed] == [
        (job["id"], job["status"]),
        (doomed, "abandoned"),
    ]
