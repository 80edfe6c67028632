"""The review items: the items and verdicts added, what they are about and what was last decided
on them (a fixed number of queries whatever the number of items), the queue's pages and depth,
and the conditional updates that claim, release and close them one by one or a key's views at
once."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import ColumnElement, and_, func, or_, select, update
from sqlalchemy.orm import Session, aliased

from flywheel.errors import NotFoundError
from flywheel.store.models import (
    Feedback,
    RecommendationRecord,
    ReviewItem,
    Sample,
    Verdict,
    new_id,
    utc_now,
)
from flywheel.store.vocabulary import Decision, ReviewSource, ReviewStatus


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


def add_item(
    session: Session,
    *,
    source: ReviewSource,
    priority: int,
    uncertainty: float,
    reasons: list[dict[str, Any]],
    sample_id: str | None,
    recommendation_id: str | None,
    group_key: str | None,
    suggestion: dict[str, Any] | None,
    round_: int,
) -> ReviewItem:
    """A new open item about the sample or the recommendation, written now; ``group_key`` is the
    key whose views are reviewed together with it (the item's own id when it has none)."""
    item_id = new_id()
    item = ReviewItem(
        id=item_id,
        sample_id=sample_id,
        recommendation_id=recommendation_id,
        group_key=group_key or item_id,
        source=source,
        priority=priority,
        uncertainty=float(uncertainty),
        reasons=reasons,
        suggestion=suggestion,
        round=round_,
        status=ReviewStatus.OPEN,
    )
    session.add(item)
    session.flush()
    return item


def reopen_item(session: Session, item: ReviewItem) -> None:
    """Give the item back to the queue, open and held by nobody, written now."""
    item.status, item.claimed_by, item.lease_expires_at = ReviewStatus.OPEN, None, None
    session.flush()


def add_verdict(
    session: Session,
    *,
    item_id: str,
    sample_id: str | None,
    reviewer: str,
    decision: Decision,
    parameters: dict[str, Any] | None,
    instruction: str | None,
    feedback: list[dict[str, str]],
    revision_id: str | None,
) -> Verdict:
    """A reviewer's verdict on the item, written now (``revision_id``: the sample a revision
    made)."""
    row = Verdict(
        item_id=item_id,
        sample_id=sample_id,
        reviewer=reviewer,
        decision=decision,
        parameters=parameters,
        instruction=instruction,
        feedback=feedback,
        revision_id=revision_id,
    )
    session.add(row)
    session.flush()
    return row


def item_rows(session: Session, item: ReviewItem) -> ItemRows:
    """One item's rows (:func:`items_rows` of one)."""
    return items_rows(session, [item])[0]


def items_rows(session: Session, items: Sequence[ReviewItem]) -> list[ItemRows]:
    """Each item's rows, in the items' order: one query for the samples and one for the
    recommendations, however many items there are."""
    sample_ids = {item.sample_id for item in items if item.sample_id}
    recommendation_ids = {item.recommendation_id for item in items if item.recommendation_id}
    found_samples = (
        {row.id: row for row in session.scalars(select(Sample).where(Sample.id.in_(sample_ids)))}
        if sample_ids
        else {}
    )
    found_recommendations = (
        {
            row.id: row
            for row in session.scalars(
                select(RecommendationRecord).where(RecommendationRecord.id.in_(recommendation_ids))
            )
        }
        if recommendation_ids
        else {}
    )
    return [
        ItemRows(
            item,
            found_samples.get(item.sample_id) if item.sample_id else None,
            found_recommendations.get(item.recommendation_id) if item.recommendation_id else None,
        )
        for item in items
    ]


def last_verdict(session: Session, item_id: str) -> tuple[Verdict, Sample | None] | None:
    """The newest verdict on ``item_id`` and the sample it left (the revision, else the item's
    sample); ``None`` when the item has no verdict."""
    verdict = session.scalar(
        select(Verdict).where(Verdict.item_id == item_id).order_by(Verdict.created_at.desc())
    )
    if verdict is None:
        return None
    sample_id = verdict.revision_id or verdict.sample_id
    return verdict, session.get(Sample, sample_id) if sample_id else None


def last_group_decisions(session: Session, key: str) -> list[str]:
    """The decision on each view of ``key`` that its last closing settled (the views closed at
    the group's newest ``closed_at``); empty when none was closed."""
    closed = (
        select(func.max(ReviewItem.closed_at)).where(ReviewItem.group_key == key).scalar_subquery()
    )
    return list(
        session.scalars(
            select(Verdict.decision)
            .join(ReviewItem, ReviewItem.id == Verdict.item_id)
            .where(ReviewItem.group_key == key, ReviewItem.closed_at == closed)
        )
    )


def get_item(session: Session, item_id: str) -> ReviewItem:
    """The item; :class:`NotFoundError` when there is none of that id."""
    item = session.get(ReviewItem, item_id)
    if item is None:
        raise NotFoundError("review item", item_id)
    return item


def reread_item(session: Session, item_id: str) -> ReviewItem:
    """The item as the database has it now (the conditional updates bypass the session)."""
    item = get_item(session, item_id)
    session.refresh(item)
    return item


def undecided_item_about(
    session: Session, *, sample_id: str | None, recommendation_id: str | None
) -> ReviewItem | None:
    """The undecided item about ``sample_id`` (when given, else ``recommendation_id``), if any."""
    return session.scalar(
        select(ReviewItem).where(
            ReviewItem.status != ReviewStatus.DONE,
            ReviewItem.sample_id == sample_id
            if sample_id is not None
            else ReviewItem.recommendation_id == recommendation_id,
        )
    )


def _available(now: datetime) -> ColumnElement[bool]:
    """Items nobody holds: open, or claimed under a lease that has expired."""
    return or_(
        ReviewItem.status == ReviewStatus.OPEN,
        and_(ReviewItem.status == ReviewStatus.CLAIMED, ReviewItem.lease_expires_at < now),
    )


def _claimable_by(reviewer: str, now: datetime) -> ColumnElement[bool]:
    """Items ``reviewer`` may claim: those nobody holds and those they hold already."""
    return or_(
        _available(now),
        and_(ReviewItem.status == ReviewStatus.CLAIMED, ReviewItem.claimed_by == reviewer),
    )


def _held_by(reviewer: str, now: datetime) -> ColumnElement[bool]:
    """Items ``reviewer`` holds under a lease that has not expired at ``now``."""
    return and_(
        ReviewItem.status == ReviewStatus.CLAIMED,
        ReviewItem.claimed_by == reviewer,
        ReviewItem.lease_expires_at >= now,
    )


@dataclass(frozen=True)
class QueuePage:
    items: list[ReviewItem]
    count: int


def list_queue(session: Session, *, limit: int = 50, offset: int = 0) -> QueuePage:
    """Items a reviewer may claim now, by priority, then uncertainty, then age."""
    claimable = _available(utc_now())
    count = session.scalar(select(func.count()).select_from(ReviewItem).where(claimable)) or 0
    items = session.scalars(
        select(ReviewItem)
        .where(claimable)
        .order_by(ReviewItem.priority.desc(), ReviewItem.uncertainty.desc(), ReviewItem.created_at)
        .limit(limit)
        .offset(offset)
    ).all()
    return QueuePage(list(items), count)


def claim_item(
    session: Session, item_id: str, reviewer: str, *, now: datetime, until: datetime
) -> bool:
    """Claim the item for ``reviewer`` until ``until`` if nobody else holds it at ``now`` (their
    own claim is renewed), in one conditional UPDATE; whether it did."""
    result = session.execute(
        update(ReviewItem)
        .where(ReviewItem.id == item_id, _claimable_by(reviewer, now))
        .values(status=ReviewStatus.CLAIMED, claimed_by=reviewer, lease_expires_at=until)
        .execution_options(synchronize_session=False)
    )
    return bool(result.rowcount == 1)  # type: ignore[attr-defined]


def close_item(session: Session, item_id: str, reviewer: str, *, now: datetime) -> bool:
    """Close the item at ``now`` if ``reviewer`` holds an unexpired claim on it, in one
    conditional UPDATE on (holder, status, lease); whether it did."""
    result = session.execute(
        update(ReviewItem)
        .where(ReviewItem.id == item_id, _held_by(reviewer, now))
        .values(status=ReviewStatus.DONE, closed_at=now, lease_expires_at=None)
        .execution_options(synchronize_session=False)
    )
    return bool(result.rowcount == 1)  # type: ignore[attr-defined]


def depth(session: Session) -> int:
    """Items not yet decided (open or claimed)."""
    return (
        session.scalar(
            select(func.count())
            .select_from(ReviewItem)
            .where(ReviewItem.status != ReviewStatus.DONE)
        )
        or 0
    )


UNDECIDED = (ReviewStatus.OPEN, ReviewStatus.CLAIMED)


def depth_by_status(session: Session) -> dict[str, int]:
    """Items not yet decided, by status: each of :data:`UNDECIDED`, zero when none."""
    counts = session.execute(
        select(ReviewItem.status, func.count())
        .where(ReviewItem.status.in_(UNDECIDED))
        .group_by(ReviewItem.status)
    )
    return {**dict.fromkeys(UNDECIDED, 0), **{status: count for status, count in counts}}


ViewRow = tuple[ReviewItem, Sample | None, RecommendationRecord | None, str | None]
"""An undecided item, its sample, its live recommendation and its cell."""


def undecided_views(session: Session, key: str | None = None) -> list[ViewRow]:
    """Every undecided item (or only ``key``'s), oldest first, as a :data:`ViewRow`.

    One query: the cell is the live recommendation's or, for feedback, the cell of the
    recommendation the feedback answered.
    """
    live = aliased(RecommendationRecord)
    answered = aliased(RecommendationRecord)
    query = (
        select(ReviewItem, Sample, live, func.coalesce(live.cell_id, answered.cell_id))
        .outerjoin(Sample, Sample.id == ReviewItem.sample_id)
        .outerjoin(live, live.id == ReviewItem.recommendation_id)
        .outerjoin(Feedback, Feedback.sample_id == ReviewItem.sample_id)
        .outerjoin(answered, answered.id == Feedback.recommendation_id)
        .where(ReviewItem.status != ReviewStatus.DONE)
        .order_by(ReviewItem.created_at, ReviewItem.id)
        # The conditional updates bypass the session: read the rows as the database has them.
        .execution_options(populate_existing=True)
    )
    if key is not None:
        query = query.where(ReviewItem.group_key == key)
    return [
        (item, sample, live_row, cell) for item, sample, live_row, cell in session.execute(query)
    ]


def claim_group_items(
    session: Session, key: str, reviewer: str, *, now: datetime, until: datetime
) -> None:
    """Claim for ``reviewer`` until ``until`` every undecided view of ``key`` that nobody else
    holds at ``now`` (their own claims renewed): one conditional UPDATE, the rows locked first."""
    _lock_group(session, key)
    session.execute(
        update(ReviewItem)
        .where(ReviewItem.group_key == key, _claimable_by(reviewer, now))
        .values(status=ReviewStatus.CLAIMED, claimed_by=reviewer, lease_expires_at=until)
        .execution_options(synchronize_session=False)
    )


def release_group_items(session: Session, key: str, reviewer: str) -> list[str]:
    """Give the views of ``key`` that ``reviewer`` claimed back to the queue; their ids."""
    return list(
        session.scalars(
            update(ReviewItem)
            .where(
                ReviewItem.group_key == key,
                ReviewItem.status == ReviewStatus.CLAIMED,
                ReviewItem.claimed_by == reviewer,
            )
            .values(status=ReviewStatus.OPEN, claimed_by=None, lease_expires_at=None)
            .returning(ReviewItem.id)
            .execution_options(synchronize_session=False)
        ).all()
    )


def close_group_items(session: Session, key: str, reviewer: str, *, now: datetime) -> list[str]:
    """Close at ``now`` every view of ``key`` that ``reviewer`` holds an unexpired claim on: one
    conditional UPDATE on (holder, status, lease), the rows locked first; the ids closed."""
    _lock_group(session, key)
    return list(
        session.scalars(
            update(ReviewItem)
            .where(ReviewItem.group_key == key, _held_by(reviewer, now))
            .values(status=ReviewStatus.DONE, closed_at=now, lease_expires_at=None)
            .returning(ReviewItem.id)
            .execution_options(synchronize_session=False)
        ).all()
    )


def _lock_group(session: Session, key: str) -> None:
    """Lock the group's rows in id order before updating them, so that two transactions
    updating one group wait for each other instead of deadlocking (no-op on SQLite, whose
    writers take the whole database)."""
    session.execute(
        select(ReviewItem.id)
        .where(ReviewItem.group_key == key, ReviewItem.status != ReviewStatus.DONE)
        .order_by(ReviewItem.id)
        .with_for_update()
    ).all()


def items_by_id(session: Session, ids: Iterable[str]) -> list[ReviewItem]:
    """The named items, oldest first, as the database has them now."""
    query = (
        select(ReviewItem)
        .where(ReviewItem.id.in_(list(ids)))
        .order_by(ReviewItem.created_at, ReviewItem.id)
        .execution_options(populate_existing=True)
    )
    return list(session.scalars(query))


def ever_queued(session: Session, key: str) -> bool:
    """Whether any item, decided or not, has the group key ``key``."""
    query = select(ReviewItem.id).where(ReviewItem.group_key == key).limit(1)
    return session.scalar(query) is not None


def keys_of(session: Session, item_ids: Iterable[str]) -> dict[str, str]:
    """The key each named item belongs to (items that do not exist are left out)."""
    ids = list(item_ids)
    if not ids:
        return {}
    query = select(ReviewItem.id, ReviewItem.group_key).where(ReviewItem.id.in_(ids))
    return {item_id: key for item_id, key in session.execute(query)}
