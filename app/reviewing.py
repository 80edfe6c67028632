"""What the review API and the review page share: an item's rows and applying a verdict."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session

from app.state import ServiceState
from flywheel.review.bulk import BulkOutcome, accept_selection
from flywheel.review.groups import QueueFilter
from flywheel.review.verdicts import (
    FeedbackNote,
    VerdictInput,
    VerdictOutcome,
    ViewVerdict,
    decide,
    decide_group,
)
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


def judging(state: ServiceState) -> dict[str, Any]:
    """What every verdict is judged with: the profile, the checks, the round limit, the refiner."""
    return {
        "profile": state.profile,
        "check_sample": state.checker.check_sample,
        "round_limit": state.settings.review_round_limit,
        "refiner": state.refiner,
    }


@contextmanager
def deciding(
    state: ServiceState, item_id: str, reviewer: str, verdict: VerdictInput
) -> Iterator[VerdictOutcome]:
    """Apply a verdict in one transaction; read the outcome inside the ``with`` block."""
    with transaction(state.sessions) as session:
        yield decide(session, item_id, reviewer, verdict, **judging(state))


@contextmanager
def deciding_group(
    state: ServiceState,
    key: str,
    reviewer: str,
    verdict: VerdictInput,
    exceptions: Sequence[ViewVerdict] = (),
) -> Iterator[list[VerdictOutcome]]:
    """:func:`deciding` for every view of a key the reviewer holds, ``exceptions`` aside."""
    with transaction(state.sessions) as session:
        yield decide_group(session, key, reviewer, verdict, exceptions=exceptions, **judging(state))


def accepting(
    state: ServiceState,
    selection: QueueFilter,
    reviewer: str,
    feedback: tuple[FeedbackNote, ...] = (),
) -> BulkOutcome:
    """Accept every claimable group ``selection`` picks, a transaction per key."""
    return accept_selection(
        state.sessions,
        selection,
        reviewer,
        lease=state.settings.review_lease(),
        feedback=feedback,
        **judging(state),
    )
