"""What the review API and the review page share: applying a verdict."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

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
