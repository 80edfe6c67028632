"""The retrain endpoints on a service whose active model was trained outside the flywheel."""

from __future__ import annotations

import time
from typing import Any

from flywheel.store import samples
from flywheel.store.database import transaction
from flywheel.store.photos import PhotoStore
from scanhd.images import decode_image
from tests.app.service.conftest import Service


def wait_for(service: Service, job: dict[str, Any]) -> dict[str, Any]:
    deadline = time.monotonic() + 120
    while job["status"] == "running":
        assert time.monotonic() < deadline, job
        time.sleep(0.2)
        job = service.client.get(
            f"/v1/models/retrain/{job['id']}", headers=service.headers("admin")
        ).json()
    return job


def test_a_retrain_from_a_version_trained_elsewhere_is_full(service: Service, photo: bytes) -> None:
    with transaction(service.state.sessions) as session:
        sha256 = PhotoStore(service.data_dir / "photos").put(
            session, photo, decode_image(photo), "JPEG"
        )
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
