"""The expert review queue: items and their leases (the order reviewers see them in is
:func:`flywheel.store.review_items.list_queue`'s).

An item is claimed with a lease; the claim is one conditional UPDATE, so on SQLite and
PostgreSQL alike two reviewers can never hold the same item. An expired lease returns the item
to the queue without anyone releasing it.
"""

from __future__ import annotations

from collections.abc import Callable
from datetime import timedelta
from typing import Any

from sqlalchemy.orm import Session

from flywheel.errors import ConflictError
from flywheel.store import review_items, samples
from flywheel.store.models import ReviewItem, utc_now
from flywheel.store.vocabulary import ReviewSource, ReviewStatus

DEFAULT_LEASE = timedelta(minutes=15)

PRIORITY = {ReviewSource.FEEDBACK: 30, ReviewSource.CHECK: 20, ReviewSource.LIVE: 10}
"""Base priority by source: a scan that went wrong first, then failing checks, then doubts."""


def enqueue(
    session: Session,
    *,
    source: ReviewSource,
    reasons: list[dict[str, Any]],
    uncertainty: float,
    sample_id: str | None = None,
    recommendation_id: str | None = None,
    suggestion: dict[str, Any] | None = None,
    round_: int = 0,
) -> ReviewItem:
    """Queue a sample (or a live recommendation) for review, once per open item."""
    if (sample_id is None) == (recommendation_id is None):
        raise ValueError("an item is about exactly one sample or one recommendation")
    existing = review_items.undecided_item_about(
        session, sample_id=sample_id, recommendation_id=recommendation_id
    )
    if existing is not None:
        existing.reasons = [*existing.reasons, *reasons]
        existing.priority = max(existing.priority, _priority(source, reasons))
        existing.uncertainty = max(existing.uncertainty, uncertainty)
        return existing
    return review_items.add_item(
        session,
        source=source,
        priority=_priority(source, reasons),
        uncertainty=uncertainty,
        reasons=reasons,
        sample_id=sample_id,
        recommendation_id=recommendation_id,
        group_key=_group_key(session, sample_id),
        suggestion=suggestion,
        round_=round_,
    )


def _group_key(session: Session, sample_id: str | None) -> str | None:
    """The key whose views are reviewed together with this sample, if it has one."""
    sample = samples.find_sample(session, sample_id) if sample_id is not None else None
    return sample.key if sample is not None else None


def _priority(source: ReviewSource, reasons: list[dict[str, Any]]) -> int:
    return PRIORITY[source] + len(reasons)


def claim(
    session: Session, item_id: str, reviewer: str, lease: timedelta = DEFAULT_LEASE
) -> ReviewItem:
    """Take the item for ``lease``; refused with :class:`ConflictError` if someone holds it.

    Claiming an item one already holds renews the lease.
    """
    now = utc_now()
    claimed = review_items.claim_item(session, item_id, reviewer, now=now, until=now + lease)
    return _changed(session, item_id, claimed, lambda item: f"is claimed by {item.claimed_by}")


def holding(session: Session, item_id: str, reviewer: str) -> ReviewItem:
    """The item, if ``reviewer`` holds an unexpired claim on it; else :class:`ConflictError`."""
    item = review_items.get_item(session, item_id)
    if item.status == ReviewStatus.DONE:
        raise ConflictError(f"review item {item_id} is already decided")
    expired = item.lease_expires_at is not None and item.lease_expires_at < utc_now()
    if item.status != ReviewStatus.CLAIMED or item.claimed_by != reviewer or expired:
        raise ConflictError(f"review item {item_id} is not claimed by {reviewer}; claim it first")
    return item


def settle(session: Session, item_id: str, reviewer: str) -> ReviewItem:
    """Close the item for ``reviewer``'s verdict, if they hold an unexpired claim on it.

    One conditional update on (holder, status, lease) does it, so that of two verdicts sent
    at once exactly one closes the item: the database lets the second update wait for the
    first's commit and then find nothing to change (:class:`ConflictError`). A verdict takes
    the item first and writes its rows after, in the same transaction.
    """
    closed = review_items.close_item(session, item_id, reviewer, now=utc_now())
    return _changed(
        session, item_id, closed, lambda item: f"is not claimed by {reviewer}; claim it first"
    )


def _changed(
    session: Session, item_id: str, changed: bool, refusal: Callable[[ReviewItem], str]
) -> ReviewItem:
    """The item after a conditional update; :class:`ConflictError` if it changed nothing
    (``refusal`` says why, unless the item is already decided)."""
    item = review_items.reread_item(session, item_id)
    if not changed:
        if item.status == ReviewStatus.DONE:
            raise ConflictError(f"review item {item_id} is already decided")
        raise ConflictError(f"review item {item_id} {refusal(item)}")
    return item


def release(session: Session, item_id: str, reviewer: str) -> ReviewItem:
    """Give the item back to the queue (a skip)."""
    item = holding(session, item_id, reviewer)
    review_items.reopen_item(session, item)
    return item
