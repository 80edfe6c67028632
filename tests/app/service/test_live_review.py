"""Flagged live answers reach the review queue off the request path, by a budget per cell."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from prometheus_client.parser import text_string_to_metric_families
from sqlalchemy import select

from app.worker.live_reviews import LiveReviewTriage
from flywheel.review.live import WINDOW
from flywheel.store.models import RecommendationRecord, ReviewItem, utc_now
from scanhd import artifact
from tests.app.service.conftest import Artifact, Service, register, role_keys, running


@pytest.fixture(scope="module")
def doubtful_model(model: Artifact) -> Artifact:
    """The small model with review thresholds no margin reaches: every answer is flagged."""
    loaded = artifact.load(model.data)
    loaded.recommender.review_thresholds_ = np.full(
        len(loaded.recommender.review_thresholds_), 10.0, dtype=np.float32
    )
    old = loaded.manifest
    manifest = artifact.build_manifest(
        loaded.recommender,
        encoder_name=old["encoder"]["name"],
        encoder_fingerprint=old["encoder"]["fingerprint"],
        image_dim=old["dimensions"]["image"],
        text_dim=old["dimensions"]["text"],
        data_hash=old["training"]["data_hash"],
        samples=old["training"]["samples"],
        metrics=old["metrics"],
    )
    return Artifact(artifact.to_bytes(loaded.recommender, manifest), manifest)


@pytest.fixture
def doubtful(backend: str, tmp_path: Path, doubtful_model: Artifact) -> Iterator[Service]:
    """A service answering with the doubtful model; no worker runs, so each test decides when
    the window closes (with :func:`triage`)."""
    register(backend, doubtful_model, active=doubtful_model.version)
    with running(backend, tmp_path / "data", role_keys(backend)) as started:
        yield started


def triage(service: Service) -> LiveReviewTriage:
    """The worker's triage on the service's database, one live item per cell and hour."""
    return LiveReviewTriage(service.state.sessions, per_hour=1)


def not_queued(service: Service) -> Counter[str]:
    text = service.client.get("/metrics").text
    counts: Counter[str] = Counter()
    for family in text_string_to_metric_families(text):
        if family.name == "scanhd_live_answers_not_queued":
            for sample in family.samples:
                if sample.name.endswith("_total"):
                    counts[sample.labels["reason"]] = int(sample.value)
    return counts


def test_a_flagged_answer_becomes_an_item_only_after_its_response(
    doubtful: Service, photo: bytes
) -> None:
    response = doubtful.recommend(photo, cell_id="cell-07")
    assert response.status_code == 200 and response.json()["review_recommended"]
    assert doubtful.count(ReviewItem) == 0
    answer_id = response.json()["recommendation_id"]
    with doubtful.session() as session:
        assert session.get_one(RecommendationRecord, answer_id).review_triage == "pending"
    assert triage(doubtful).run(utc_now() + WINDOW) == Counter(queued=1)
    with doubtful.session() as session:
        item = session.scalars(select(ReviewItem)).one()
        record = session.get_one(RecommendationRecord, answer_id)
    assert (item.recommendation_id, item.source) == (answer_id, "live")
    assert item.uncertainty == pytest.approx(record.review_uncertainty) and item.uncertainty > 0
    assert record.review_triage == "queued"


def test_live_answers_reach_the_queue_by_budget_once_per_pair_and_are_counted(
    doubtful: Service, world_photos: list[Path]
) -> None:
    before = not_queued(doubtful)
    photos = [path.read_bytes() for path in world_photos[:5]]
    answers = [doubtful.recommend(image, cell_id="cell-07") for image in photos]
    answers += [doubtful.recommend(photos[0], cell_id="cell-07") for _ in range(2)]
    assert all(answer.status_code == 200 for answer in answers)
    assert doubtful.count(ReviewItem) == 0
    decided = triage(doubtful).run(utc_now() + WINDOW)
    assert decided == Counter(queued=1, budget=4, duplicate=2)
    with doubtful.session() as session:
        [item] = session.scalars(select(ReviewItem)).all()
        uncertainties = {
            record.id: record.review_uncertainty
            for record in session.scalars(select(RecommendationRecord))
        }
    assert uncertainties[str(item.recommendation_id)] == max(uncertainties.values())
    assert not_queued(doubtful) - before == Counter(budget=4, duplicate=2)
    # Another cell has its own budget, but a pair already queued is not queued again.
    ids = [answer.json()["recommendation_id"] for answer in answers]
    queued_photo = photos[ids.index(item.recommendation_id)]
    again = doubtful.recommend(queued_photo, cell_id="cell-08")
    fresh = doubtful.recommend(next(p for p in photos if p != queued_photo), cell_id="cell-08")
    assert again.status_code == fresh.status_code == 200
    assert triage(doubtful).run(utc_now() + WINDOW) == Counter(queued=1, duplicate=1)
    assert not_queued(doubtful) - before == Counter(budget=4, duplicate=3)
