"""What the review API and the review page share: an item's rows and applying a verdict."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from sqlalchemy.orm import Session

from app.state import ServiceState
from flywheel.review.verdicts import VerdictInput, VerdictOutcome, decide
from flywheel.store.database import transaction
from flywheel.store.models import RecommendationRecord, ReviewItem, Sample


@dataclass(frozen=True)
class ItemRows:
    """A review item with what it is about: a stored sample or a live recommendation."""

    item: ReviewItem
    sample: Sample | None
    recommendation: RecommendationRecord | None

    @property
    def subject(self) -> Sample | RecommendationRecord:
        """The sample, or for a live item the recommendation (both have photo and instruction)."""
        subject = self.sample or self.recommendation
        assert subject is not None
        return subject


def item_rows(session: Session, item: ReviewItem) -> ItemRows:
    sample = session.get(Sample, item.sample_id) if item.sample_id else None
    recommendation = (
        session.get(RecommendationRecord, item.recommendation_id)
        if item.recommendation_id
        else None
    )
    return ItemRows(item, sample, recommendation)


@contextmanager
def deciding(
    state: ServiceState, item_id: str, reviewer: str, verdict: VerdictInput
) -> Iterator[VerdictOutcome]:
    """Apply a verdict in one transaction; read the outcome inside the ``with`` block.

    Retraining is nudged once the transaction has committed.
    """
    with transaction(state.sessions) as session:
        yield decide(
            session,
            item_id,
            reviewer,
            verdict,
            profile=state.profile,
            check_sample=state.flywheel.check_sample,
            round_limit=state.settings.review_round_limit,
            refiner=state.flywheel.refiner,
        )
    state.flywheel.changed()
