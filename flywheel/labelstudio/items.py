"""What a queue item puts before a reviewer: the instruction, the photo and the levels to judge."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session

from flywheel.review.verdicts import recommended_levels
from flywheel.store import records, samples
from flywheel.store.models import RecommendationRecord, ReviewItem, Sample


@dataclass(frozen=True)
class Subject:
    instruction: str
    photo_sha256: str
    parameters: dict[str, Any]
    """The sample's parameters, or for a live item the levels the model recommended."""
    sample: Sample | None
    record: RecommendationRecord | None
    """The recommendation of a live item (which has no sample yet)."""


def subject_of(session: Session, item: ReviewItem) -> Subject:
    if item.sample_id is not None:
        sample = samples.get_sample(session, item.sample_id)
        return Subject(
            sample.instruction, sample.photo_sha256, dict(sample.parameters), sample, None
        )
    assert item.recommendation_id is not None  # an item is about a sample or a recommendation
    record = records.get_recommendation(session, item.recommendation_id)
    return Subject(
        record.instruction, record.photo_sha256, recommended_levels(record), None, record
    )
