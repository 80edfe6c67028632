"""The flywheel closed through the HTTP API: a world with wrongly labelled keys is checked on
the first start, reviewers correct it, a retrain takes the corrections, and the answers on the
affected keys improve while the held-out score does not fall."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from app.bootstrap import prepare
from app.main import create_app
from app.settings import Settings
from flywheel.importing import training_rows
from flywheel.retraining import enqueue
from flywheel.store import keys
from flywheel.store.database import make_engine, session_factory, transaction
from scanhd.dataset import MANIFEST, read_dataset
from scanhd.profile import SensorProfile
from tests.app.service.conftest import Service, worker_beside

WRONG = {"measurement_range_x": ("full", "quarter"), "light_intensity": ("low", "high")}
"""Moves that make a label wrong: each level goes to the other end of its range."""


def mislabel(world: Path, out: Path, profile: SensorProfile, count: int) -> dict[str, Any]:
    """A copy of ``world`` whose first ``count`` training keys carry wrong parameters."""
    dataset = read_dataset(world, profile)
    keys_ = dataset.column("key")
    chosen = sorted({keys_[row] for row in training_rows(keys_)})[:count]
    truth = {}
    out.mkdir()
    (out / "images").symlink_to(world / "images")
    lines = []
    for line in (world / MANIFEST).read_text().splitlines():
        record = json.loads(line)
        if record["key"] in chosen:
            truth[record["id"]] = dict(record["parameters"])
            for name, (low, high) in WRONG.items():
                record["parameters"][name] = high if record["parameters"][name] == low else low
        lines.append(json.dumps(record))
    (out / MANIFEST).write_text("\n".join(lines) + "\n")
    return {"keys": chosen, "truth": truth}


def exact_share(
    client: TestClient, headers: dict[str, str], world: Path, truth: dict[str, Any]
) -> float:
    """Share of the affected photos whose answer has every corrected parameter right."""
    right = 0
    manifest = {
        json.loads(line)["id"]: json.loads(line)
        for line in (world / MANIFEST).read_text().splitlines()
    }
    for sample_id, parameters in truth.items():
        record = manifest[sample_id]
        with (world / record["image"]).open("rb") as photo:
            answer = client.post(
                "/v1/recommend",
                headers=headers,
                files={"image": ("photo.jpg", photo, "image/jpeg")},
                data={"instruction": record["instruction"]},
            )
        assert answer.status_code == 200, answer.text
        chosen = answer.json()["parameters"]
        right += all(chosen[name]["value"] == parameters[name] for name in WRONG)
    return right / len(truth)


def manifest_id(sample: dict[str, Any]) -> str:
    """The world's id of a stored sample: its key and view."""
    view = sample["attributes"]
    return f"{sample['key']}-{view['position']}-{view['rotation']}-{view['lighting']}"


@pytest.mark.slow
def test_reviewed_corrections_retrain_the_memories(
    tmp_path: Path, small_world: Path, data_dir: Path, profile: SensorProfile
) -> None:
    data = tmp_path / "data"
    (data / "world").mkdir(parents=True)
    faults = mislabel(small_world, data / "world" / "small", profile, count=3)
    (data_dir / "embeddings").mkdir(exist_ok=True)
    (data / "embeddings").symlink_to(data_dir / "embeddings")
    # Sixteen training keys are too few for the slots encoding's readers (its incremental
    # corrections lower the held-out answers there, and the gate rejects them): a store this
    # small trains the projection encoding.
    settings = Settings(
        data_dir=data,
        first_start_world="small",
        first_start_encoding="projection",
        retrain_after_samples=0,
    )
    prepare(settings, progress=False)
    engine = make_engine(settings.resolved_database_url())
    with transaction(session_factory(engine)) as session:
        _, reviewer = keys.create_key(session, "reviewer", "ana")
        _, admin = keys.create_key(session, "admin", "ops")
    engine.dispose()
    as_reviewer, as_admin = {"X-API-Key": reviewer}, {"X-API-Key": admin}
    world = data / "world" / "small"

    with (
        TestClient(create_app(settings)) as client,
        worker_beside(Service(client, {}, data)) as worker,
    ):
        before = exact_share(client, as_admin, world, faults["truth"])
        caught: set[str] = set()
        while True:
            page = client.get("/v1/review/queue", headers=as_reviewer, params={"limit": 200}).json()
            items = [item for item in page["data"] if item["sample"] is not None]
            if not items:
                break
            for item in items:
                sample = item["sample"]
                assert client.post(f"/v1/review/{item['id']}/claim", headers=as_reviewer).is_success
                truth = faults["truth"].get(manifest_id(sample))
                verdict: dict[str, Any] = {"decision": "accept"}
                if truth is not None and sample["parameters"] != truth:
                    if any(reason["name"] == "knowledge" for reason in item["reasons"]):
                        caught.add(manifest_id(sample))
                    verdict = {
                        "decision": "revise",
                        "parameters": truth,
                        "feedback": [
                            {"criterion": "parameters", "note": "range and light swapped"}
                        ],
                    }
                answer = client.post(
                    f"/v1/review/{item['id']}/verdict", headers=as_reviewer, json=verdict
                )
                assert answer.status_code == 200, answer.text
        # The knowledge check caught every mislabelled view, and each was corrected.
        assert caught == set(faults["truth"])

        started = client.post("/v1/models/retrain", headers=as_admin)
        assert started.status_code == 202, started.text
        job = started.json()
        deadline = time.monotonic() + 120
        while job["status"] in ("queued", "running") and time.monotonic() < deadline:
            time.sleep(0.5)
            job = client.get(f"/v1/models/retrain/{job['id']}", headers=as_admin).json()
        assert job["status"] == "promoted", job["report"]
        holdout = job["report"]["holdout"]
        assert holdout["candidate"] >= holdout["parent"] - holdout["allowed_drop"]
        assert job["kind"] == "incremental"
        assert job["report"]["changes"]["learned"] >= len(caught)
        assert job["report"]["changes"]["needs_full_retrain"] == len(caught)
        deadline = time.monotonic() + 5
        while client.get("/readyz").json().get("model_version") != job["candidate_version"]:
            assert time.monotonic() < deadline
            time.sleep(0.1)
        after = exact_share(client, as_admin, world, faults["truth"])

        # The wrong originals were learned inside the first start's full fit, so a full
        # retrain follows by itself to take them out.
        deadline = time.monotonic() + 180
        while True:
            jobs = client.get("/v1/models/retrain", headers=as_admin).json()["data"]
            full = [job for job in jobs if job["kind"] == "full"]
            if full and full[0]["status"] not in ("queued", "running"):
                break
            assert time.monotonic() < deadline, jobs
            time.sleep(0.5)
        assert full[0]["status"] in ("promoted", "rejected"), full[0]
        assert full[0]["parent_version"] == job["candidate_version"]

        # Another replica queued a retrain: this one refuses to queue a second.
        worker.stop()
        state = client.app.state.scanhd  # type: ignore[attr-defined]
        enqueue(state.sessions, "incremental", "replica-2")
        refused = client.post("/v1/models/retrain", headers=as_admin)
        assert refused.status_code == 409 and refused.json()["error"]["code"] == "conflict"
    assert after > before, (before, after)
