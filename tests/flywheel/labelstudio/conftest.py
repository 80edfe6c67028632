"""A review queue on each database backend, and helpers to export it and import annotations."""

from __future__ import annotations

import copy
import tempfile
from collections import Counter
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from flywheel.intake import intake_recommendation
from flywheel.labelstudio.annotations import ImportSummary, import_annotations
from flywheel.labelstudio.tasks import PhotoLinks, export_tasks
from flywheel.review.routing import route_checked
from flywheel.review.store_checks import StoreChecker
from flywheel.store import samples
from flywheel.store.database import transaction
from flywheel.store.models import ReviewItem, Sample, Verdict
from flywheel.store.photo_directory import DirectoryPhotoStore
from flywheel.store.photo_links import PhotoSigner
from flywheel.store.photos import PhotoStore
from scanhd.encoders import build_encoder
from scanhd.profile import SensorProfile
from tests.flywheel.store.conftest import add_recommendation
from tests.flywheel.store.conftest import sessions as sessions  # the shared database fixture
from tests.photos import encoded

PHOTOS_URL = "http://scanhd.test:8000"
PHOTO_LINK_LIFETIME = timedelta(days=7)
LEVELS = {
    "sampling_frequency": 500,
    "measurement_range_x": "half",
    "exposure_time": 60,
    "cmos_dynamic_range": 5,
    "light_intensity": "normal",
}


@dataclass(frozen=True)
class Queue:
    """Three open items: two samples failing a check (the first more doubtful), one live."""

    doubtful: str
    checked: str
    live: str
    photos: PhotoStore


def _add_failing_sample(
    session: Session, photos: PhotoStore, *, seed: int, score: float
) -> ReviewItem:
    data = encoded("PNG", seed=seed)
    sha256 = photos.put(session, data)
    sample = samples.add_sample(
        session,
        samples.SampleInput(
            instruction="check the solder joints up close",
            photo_sha256=sha256,
            parameters=dict(LEVELS),
            provenance="import",
        ),
        actor="test",
        reason="test sample",
    )
    failing = {"name": "instruction", "passed": False, "reason": "slots differ", "score": score}
    item = route_checked(session, sample, [failing], actor="test")
    assert item is not None
    return item


@pytest.fixture
def review_queue(sessions: sessionmaker[Session], tmp_path: Path) -> Queue:
    photos = DirectoryPhotoStore(tmp_path / "photos")
    with transaction(sessions) as session:
        doubtful = _add_failing_sample(session, photos, seed=1, score=0.9)
        checked = _add_failing_sample(session, photos, seed=2, score=0.2)
        record = add_recommendation(session, photos, seed=3)
        record.review_recommended = True
        live = intake_recommendation(session, record)
        assert live is not None
        return Queue(doubtful.id, checked.id, live.id, photos)


def export(
    sessions: sessionmaker[Session], profile: SensorProfile, photos: PhotoStore, **options: Any
) -> list[dict[str, Any]]:
    with transaction(sessions) as session:
        signer = PhotoSigner.for_service(session, None)
        links = PhotoLinks(photos, PHOTOS_URL, signer, PHOTO_LINK_LIFETIME, **options)
        return export_tasks(session, profile, links, limit=50).tasks


def annotated(task: dict[str, Any], result: list[dict[str, Any]], **fields: Any) -> dict[str, Any]:
    """``task`` as Label Studio exports it once annotated with ``result``."""
    done = copy.deepcopy(task)
    done["annotations"] = [
        {
            "id": 1,
            "completed_by": 7,
            "created_at": "2026-12-14T10:00:00.000000Z",
            "was_cancelled": False,
            "result": result,
            **fields,
        }
    ]
    return done


def choice(control: str, value: str) -> dict[str, Any]:
    return {
        "id": control,
        "from_name": control,
        "to_name": "photo",
        "type": "choices",
        "value": {"choices": [value]},
    }


def text(control: str, value: str) -> dict[str, Any]:
    return {
        "id": control,
        "from_name": control,
        "to_name": "photo",
        "type": "textarea",
        "value": {"text": [value]},
    }


def run_import(
    sessions: sessionmaker[Session], profile: SensorProfile, data: str, reviewer: str | None = None
) -> ImportSummary:
    with transaction(sessions) as session:
        return import_annotations(
            session,
            data,
            profile=profile,
            check_sample=StoreChecker(
                sessions, build_encoder("lite"), profile, DirectoryPhotoStore(tempfile.mkdtemp())
            ).check_sample,
            round_limit=3,
            lease=timedelta(minutes=5),
            reviewer=reviewer,
        )


def snapshot(sessions: sessionmaker[Session]) -> dict[str, Any]:
    """Everything an import could change."""
    with sessions() as session:
        return {
            "samples": sorted(
                (row.id, row.status, repr(row.parameters))
                for row in session.scalars(select(Sample))
            ),
            "items": sorted(
                (row.id, row.status, row.claimed_by) for row in session.scalars(select(ReviewItem))
            ),
            "verdicts": Counter(row.decision for row in session.scalars(select(Verdict))),
        }
