"""Accepting a filtered selection of the queue at once, key by key.

Every group is claimed and accepted in a transaction of its own, through the same functions as a
single verdict, so each view gets the same verdict and audit rows; a group someone else holds
(or takes meanwhile) is skipped, and says why.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import timedelta

from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import ConflictError, InvalidInputError
from flywheel.review import groups
from flywheel.review.refiner import Refiner
from flywheel.review.verdicts import (
    DEFAULT_ROUND_LIMIT,
    CheckSample,
    FeedbackNote,
    VerdictInput,
    decide_group,
)
from flywheel.store.database import transaction
from flywheel.store.vocabulary import Decision
from scanhd.profile import SensorProfile


@dataclass(frozen=True)
class BulkOutcome:
    accepted: dict[str, int] = field(default_factory=dict)
    """Views accepted, by key."""
    skipped: dict[str, str] = field(default_factory=dict)
    """Why a selected key was left alone, by key."""


def accept_selection(
    sessions: sessionmaker[Session],
    selection: groups.QueueFilter,
    reviewer: str,
    *,
    lease: timedelta,
    feedback: tuple[FeedbackNote, ...] = (),
    profile: SensorProfile,
    check_sample: CheckSample,
    round_limit: int = DEFAULT_ROUND_LIMIT,
    refiner: Refiner | None = None,
) -> BulkOutcome:
    """Accept every view of every claimable group the filter selects (a filter is required)."""
    if not selection:
        raise InvalidInputError(
            "a bulk accept needs a filter: source, criterion, object_id or cell_id", "filter"
        )
    verdict = VerdictInput(Decision.ACCEPT, feedback=feedback)
    with sessions() as session:
        keys = [group.key for group in groups.list_groups(session, selection, limit=None).groups]
    outcome = BulkOutcome()
    for key in keys:
        try:
            with transaction(sessions) as session:
                groups.claim_group(session, key, reviewer, lease)
                decided = decide_group(
                    session,
                    key,
                    reviewer,
                    verdict,
                    profile=profile,
                    check_sample=check_sample,
                    round_limit=round_limit,
                    refiner=refiner,
                )
        except ConflictError as exc:
            outcome.skipped[key] = str(exc)
            continue
        outcome.accepted[key] = len(decided)
    return outcome
