"""Two ``scanhd serve`` replicas on one PostgreSQL with one ``scanhd worker``: each replica has a
data directory of its own, so all they share is the database (photos included).

A photo posted to one replica is shown by the other; a verdict given on one is learned by the
worker and served by both; a worker killed with SIGKILL in the middle of a retrain leaves the
active model serving, and the next worker retries the job, while cells' requests to both
replicas go on being answered.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import pytest

from flywheel.store.database import upgrade
from scanhd.profile import SensorProfile
from tests import canonical
from tests.app.service.conftest import Artifact, register, role_keys
from tests.app.service.server_process import serving
from tests.app.service.worker_process import NO_AUTOMATIC_RETRAIN, start_worker
from tests.postgres import PostgresServer
from tests.processes import stop

pytestmark = pytest.mark.slow

INSTRUCTION = canonical.INSTRUCTION
HEARTBEAT_S, TAKEOVER_S = 0.25, 2.0
FLYWHEEL = {
    "retrain_heartbeat_seconds": HEARTBEAT_S,
    "retrain_takeover_seconds": TAKEOVER_S,
    "retrain_tolerance_points": 100,  # every candidate is promoted: the test follows promotions
    "model_poll_seconds": 0.2,
}
CELL_PAUSE_S = 0.2
"""Between rounds of the cells' requests: a plant's pace, which leaves the worker its share of
the two cores."""
SERVED_WITHIN_S = 120
"""A generous bound for the test on a loaded machine; ``make bench`` measures the real delay."""


@dataclass(frozen=True)
class Replica:
    client: httpx.Client
    keys: dict[str, str]

    def headers(self, role: str) -> dict[str, str]:
        return {"X-API-Key": self.keys[role]}

    def model_version(self) -> str:
        version: str = self.client.get("/readyz").json()["model_version"]
        return version

    def recommend(self, photo: bytes) -> httpx.Response:
        return self.client.post(
            "/v1/recommend",
            files={"image": ("photo.jpg", photo, "image/jpeg")},
            data={"instruction": INSTRUCTION},
            headers=self.headers("cell"),
        )


@dataclass
class Cells:
    """Cells sending recommendations to every replica in turn, a few a second, until stopped."""

    replicas: list[Replica]
    photo: bytes
    answers: list[tuple[int, str]] = field(default_factory=list)
    """(status, model version or error text) of every request sent."""
    stopped: threading.Event = field(default_factory=threading.Event)

    def run(self) -> None:
        while not self.stopped.wait(CELL_PAUSE_S):
            for replica in self.replicas:
                try:
                    answer = replica.recommend(self.photo)
                except httpx.HTTPError as exc:
                    self.answers.append((0, repr(exc)))
                    continue
                body = answer.json()
                version = body.get("model_version") if answer.is_success else str(body)
                self.answers.append((answer.status_code, str(version)))


@pytest.fixture
def database(postgres: PostgresServer, model: Artifact) -> str:
    url = postgres.create_database()
    upgrade(url)
    register(url, model, active=model.version)
    return url


@pytest.fixture
def replicas(database: str, tmp_path: Path) -> Iterator[tuple[Replica, Replica]]:
    keys = role_keys(database)
    with (
        serving(database, tmp_path / "a", tmp_path / "a.log", **FLYWHEEL) as first,
        serving(database, tmp_path / "b", tmp_path / "b.log", **FLYWHEEL) as second,
        httpx.Client(base_url=f"http://127.0.0.1:{first.port}", timeout=60) as a,
        httpx.Client(base_url=f"http://127.0.0.1:{second.port}", timeout=60) as b,
    ):
        yield Replica(a, keys), Replica(b, keys)


def queue_saturated_scan(replica: Replica, photo: bytes) -> dict[str, Any]:
    """Recommend, report the scan saturated (which queues it); -> the open review item."""
    answer = replica.recommend(photo)
    assert answer.status_code == 200, answer.text
    used = {name: choice["value"] for name, choice in answer.json()["parameters"].items()}
    feedback = replica.client.post(
        "/v1/feedback",
        json={
            "recommendation_id": answer.json()["recommendation_id"],
            "parameters_used": used,
            "outcome": "saturated",
        },
        headers=replica.headers("cell"),
    )
    assert feedback.status_code == 201, feedback.text
    sample_id = feedback.json()["sample_id"]
    queue = replica.client.get("/v1/review/queue", headers=replica.headers("reviewer")).json()
    [item] = [entry for entry in queue["data"] if (entry["sample"] or {}).get("id") == sample_id]
    return dict(item)


def wait_until(condition: Any, within_s: float, what: str) -> float:
    """Poll ``condition()`` until it holds; -> the seconds it took."""
    started = time.monotonic()
    while not condition():
        assert time.monotonic() - started < within_s, f"{what} within {within_s} s"
        time.sleep(0.05)
    return time.monotonic() - started


def job(replica: Replica, job_id: str) -> dict[str, Any]:
    answer = replica.client.get(f"/v1/models/retrain/{job_id}", headers=replica.headers("admin"))
    assert answer.status_code == 200, answer.text
    return dict(answer.json())


def test_a_photo_posted_to_one_replica_is_shown_by_the_other(
    replicas: tuple[Replica, Replica], world_photos: list[Path]
) -> None:
    a, b = replicas
    photo = world_photos[0].read_bytes()
    item = queue_saturated_scan(a, photo)
    sample_id = item["sample"]["id"]

    shown = b.client.get(f"/v1/samples/{sample_id}/photo", headers=b.headers("reviewer"))
    assert shown.status_code == 200, shown.text
    assert shown.content == photo

    signed_in = b.client.post(
        "/review/sign-in", data={"api_key": b.keys["reviewer"]}, follow_redirects=False
    )
    assert signed_in.status_code == 303, signed_in.text
    page_photo = b.client.get(f"/review/items/{item['id']}/photo")
    assert page_photo.status_code == 200, page_photo.text
    assert page_photo.content == photo


def test_a_verdict_on_one_replica_is_learned_by_the_worker_and_served_by_both(
    database: str,
    replicas: tuple[Replica, Replica],
    world_photos: list[Path],
    profile: SensorProfile,
    tmp_path: Path,
) -> None:
    a, b = replicas
    canonical.add_canonical_samples_at(database, world_photos[4:6], "holdout")
    item = queue_saturated_scan(a, world_photos[0].read_bytes())
    before = a.model_version()
    worker = start_worker(database, tmp_path / "worker-data", tmp_path / "worker.log", **FLYWHEEL)
    try:
        claimed = b.client.post(f"/v1/review/{item['id']}/claim", headers=b.headers("reviewer"))
        assert claimed.status_code == 200, claimed.text
        parameters = dict(item["sample"]["parameters"])
        parameters["exposure_time"] = canonical.another_level(
            profile, "exposure_time", parameters["exposure_time"]
        )
        verdict = b.client.post(
            f"/v1/review/{item['id']}/verdict",
            json={"decision": "revise", "parameters": parameters},
            headers=b.headers("reviewer"),
        )
        assert verdict.status_code == 200, verdict.text
        wait_until(
            lambda: a.model_version() != before and b.model_version() == a.model_version(),
            SERVED_WITHIN_S,
            "both replicas serve the model that learned the verdict",
        )
    finally:
        stop(worker)
    jobs = a.client.get("/v1/models/retrain", headers=a.headers("admin")).json()["data"]
    [learned] = [row for row in jobs if row["candidate_version"] == a.model_version()]
    assert learned["status"] == "promoted", learned
    assert learned["started_by"].startswith("auto"), learned
    for replica in (a, b):
        answer = replica.recommend(world_photos[1].read_bytes())
        assert answer.status_code == 200, answer.text
        assert answer.json()["model_version"] == learned["candidate_version"]


@pytest.mark.timeout(1200)
def test_a_worker_killed_mid_retrain_leaves_both_replicas_serving_and_the_next_retries(
    database: str,
    replicas: tuple[Replica, Replica],
    world_photos: list[Path],
    small_world: Path,
    tmp_path: Path,
) -> None:
    a, b = replicas
    canonical.add_canonical_samples_at(database, world_photos[4:6], "holdout")
    # Enough training samples that the full retrain is still embedding them when it is killed.
    manifest = (small_world / "manifest.jsonl").read_text(encoding="utf-8").splitlines()
    photos = [small_world / json.loads(line)["image"] for line in manifest]
    canonical.add_canonical_samples_at(
        database, photos[len(world_photos) : len(world_photos) + 200], "train"
    )
    active = a.model_version()
    cells = Cells([a, b], world_photos[2].read_bytes())
    traffic = threading.Thread(target=cells.run, name="cells", daemon=True)
    traffic.start()
    doomed = start_worker(
        database, tmp_path / "doomed", tmp_path / "doomed.log", **FLYWHEEL, **NO_AUTOMATIC_RETRAIN
    )
    successor = None
    try:
        queued = a.client.post(
            "/v1/models/retrain", json={"kind": "full"}, headers=a.headers("admin")
        )
        assert queued.status_code == 202, queued.text
        job_id = queued.json()["id"]
        wait_until(lambda: job(b, job_id)["status"] == "running", 60, "the worker claims it")
        doomed.kill()  # SIGKILL: no cleanup, the lease is left behind
        doomed.wait()
        # The active model goes on serving on both replicas while nobody retrains.
        time.sleep(TAKEOVER_S)
        assert (a.model_version(), b.model_version()) == (active, active)

        successor = start_worker(
            database, tmp_path / "next", tmp_path / "next.log", **FLYWHEEL, **NO_AUTOMATIC_RETRAIN
        )
        wait_until(
            lambda: job(a, job_id)["report"].get("retried_by") is not None,
            60,
            "the next worker takes the dead one's job over",
        )
        retry_id = job(a, job_id)["report"]["retried_by"]
        wait_until(
            lambda: job(a, retry_id)["status"] not in ("queued", "running"), 300, "the retry ends"
        )
        retry = job(a, retry_id)
        assert retry["status"] == "promoted", retry
        wait_until(
            lambda: a.model_version() == b.model_version() == retry["candidate_version"],
            30,
            "both replicas serve the retried job's model",
        )
    finally:
        cells.stopped.set()
        traffic.join(timeout=120)
        doomed.kill()
        if successor is not None:
            stop(successor)
    assert job(a, job_id)["status"] == "abandoned"
    failures = [answer for answer in cells.answers if answer[0] != 200]
    assert cells.answers and not failures, failures[:5]
    served = {version for _, version in cells.answers}
    assert served <= {active, retry["candidate_version"]}, served
    assert active in served
