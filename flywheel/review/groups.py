"""The views of one key, reviewed together: listing, filtering, one claim and one settlement.

A key is photographed from many views (positions, rotations, lighting) under one label, so the
queue shows a key once: its undecided items form a group (``ReviewItem.group_key``, the sample's
key, else the item's own id). A claim takes every view in one conditional UPDATE and is refused
as a whole when someone else holds any of them; a verdict closes the views its reviewer holds in
one conditional UPDATE, so of two verdicts sent at once exactly one closes the group.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from datetime import datetime, timedelta

from sqlalchemy.orm import Session

from flywheel.checks.margins import ParameterMargin
from flywheel.errors import ConflictError, InvalidInputError, NotFoundError
from flywheel.review.margins import item_margin
from flywheel.review.queue import DEFAULT_LEASE
from flywheel.store import review_items
from flywheel.store.models import ReviewItem, utc_now
from flywheel.store.vocabulary import ReviewSource, ReviewStatus

SORTS = ("priority", "margin")
"""``priority``: most urgent source and most failing checks first; ``margin``: the views the
model is least sure of first."""


@dataclass(frozen=True)
class QueueFilter:
    """Which groups to show: each given field must match at least one of the group's views."""

    source: str | None = None
    criterion: str | None = None
    """The name of a failing check or trigger among a view's reasons."""
    object_id: str | None = None
    cell_id: str | None = None

    def __bool__(self) -> bool:
        return any((self.source, self.criterion, self.object_id, self.cell_id))

    def admits(self, group: ReviewGroup) -> bool:
        return (
            (self.source is None or self.source in group.sources)
            and (self.criterion is None or self.criterion in group.criteria)
            and (self.object_id is None or self.object_id == group.object_id)
            and (self.cell_id is None or self.cell_id in group.cells)
        )


@dataclass(frozen=True)
class ReviewGroup:
    """The undecided items of one key, oldest first."""

    key: str
    items: tuple[ReviewItem, ...]
    object_id: str | None
    cells: frozenset[str] = field(default_factory=frozenset)
    margins: Mapping[str, ParameterMargin | None] = field(default_factory=dict)
    """Each view's smallest parameter margin (:func:`item_margin`), by item id."""

    @property
    def priority(self) -> int:
        return max(item.priority for item in self.items)

    @property
    def closest(self) -> ParameterMargin | None:
        """The model's closest call over all views: the smallest margin, parameter named."""
        known = [margin for margin in self.margins.values() if margin is not None]
        return min(known, key=lambda margin: margin.margin, default=None)

    @property
    def doubt(self) -> tuple[bool, float]:
        """Sorts the least sure first, and keys without model scores after every other."""
        closest = self.closest
        return (closest is None, closest.margin if closest is not None else 0.0)

    @property
    def sources(self) -> frozenset[ReviewSource]:
        return frozenset(item.source for item in self.items)

    @property
    def criteria(self) -> frozenset[str]:
        return frozenset(reason.get("name", "") for item in self.items for reason in item.reasons)

    @property
    def created_at(self) -> datetime:
        return min(item.created_at for item in self.items)

    def holder(self, now: datetime) -> str | None:
        """Who holds an unexpired claim on any of the views (``None`` when nobody does)."""
        return next((item.claimed_by for item in self.items if _held(item, now)), None)


@dataclass(frozen=True)
class GroupPage:
    groups: list[ReviewGroup]
    count: int


def list_groups(
    session: Session,
    selection: QueueFilter = QueueFilter(),
    *,
    sort: str = "priority",
    limit: int | None = 50,
    offset: int = 0,
) -> GroupPage:
    """Groups a reviewer may claim now (nobody holds any of their views), filtered and sorted."""
    if sort not in SORTS:
        raise InvalidInputError(f"sort must be one of {', '.join(SORTS)}")
    now = utc_now()
    groups = [
        group
        for group in undecided_groups(session)
        if group.holder(now) is None and selection.admits(group)
    ]
    if sort == "margin":
        groups.sort(key=lambda group: (group.doubt, -group.priority, group.created_at))
    else:
        groups.sort(key=lambda group: (-group.priority, group.doubt, group.created_at))
    end = None if limit is None else offset + limit
    return GroupPage(groups[offset:end], len(groups))


def claimed_groups(session: Session) -> list[ReviewGroup]:
    """Groups someone holds now, the claim that expires first first."""
    now = utc_now()
    held = [group for group in undecided_groups(session) if group.holder(now) is not None]
    return sorted(held, key=lambda group: min(_expiries(group)))


def _expiries(group: ReviewGroup) -> Iterable[datetime]:
    return (item.lease_expires_at for item in group.items if item.lease_expires_at is not None)


def undecided_groups(session: Session, key: str | None = None) -> list[ReviewGroup]:
    """Every group with an undecided view (or only ``key``'s), with its object, cells, margins.

    One query (:func:`~flywheel.store.review_items.undecided_views`): the view's object is its
    sample's, its cell the one the store reads with it.
    """
    items: dict[str, dict[str, ReviewItem]] = {}
    objects: dict[str, str | None] = {}
    cells: dict[str, set[str]] = {}
    margins: dict[str, dict[str, ParameterMargin | None]] = {}
    for item, sample, recommendation, cell_id in review_items.undecided_views(session, key):
        group = item.group_key
        items.setdefault(group, {})[item.id] = item
        objects[group] = objects.get(group) or (sample.object_id if sample else None)
        cells.setdefault(group, set()).update([cell_id] if cell_id else [])
        margins.setdefault(group, {})[item.id] = item_margin(sample, recommendation)
    return [
        ReviewGroup(key, tuple(views.values()), objects[key], frozenset(cells[key]), margins[key])
        for key, views in items.items()
    ]


def get_group(session: Session, key: str) -> ReviewGroup:
    """The undecided views of ``key``; :class:`NotFoundError` when there are none."""
    found = undecided_groups(session, key)
    if not found:
        if review_items.ever_queued(session, key):
            raise ConflictError(f"review group {key} is already decided")
        raise NotFoundError("review group", key)
    return found[0]


def claim_group(
    session: Session, key: str, reviewer: str, lease: timedelta = DEFAULT_LEASE
) -> ReviewGroup:
    """Take every undecided view of ``key`` for ``lease``, or none of them.

    Refused with :class:`ConflictError` (and the transaction rolled back by its caller) when
    anyone else holds a view; claiming a group one already holds renews the lease.
    """
    now = utc_now()
    review_items.claim_group_items(session, key, reviewer, now=now, until=now + lease)
    group = get_group(session, key)
    others = {item.claimed_by for item in group.items if item.claimed_by not in (reviewer, None)}
    if others:
        raise ConflictError(f"review group {key} is claimed by {', '.join(sorted(others))}")
    return group


def release_group(session: Session, key: str, reviewer: str) -> ReviewGroup:
    """Give the views ``reviewer`` holds back to the queue (a skip)."""
    released = review_items.release_group_items(session, key, reviewer)
    group = get_group(session, key)
    if not released:
        raise ConflictError(f"review group {key} is not claimed by {reviewer}; claim it first")
    return group


def settle_group(session: Session, key: str, reviewer: str) -> list[ReviewItem]:
    """Close every view of ``key`` that ``reviewer`` holds, for their verdict; the closed items.

    One conditional UPDATE on (holder, status, lease) over the group: of two verdicts sent at
    once the second waits for the first's commit and then closes nothing (:class:`ConflictError`).
    """
    closed = review_items.close_group_items(session, key, reviewer, now=utc_now())
    if not closed:
        get_group(session, key)  # already decided, or never queued
        raise ConflictError(f"review group {key} is not claimed by {reviewer}; claim it first")
    return review_items.items_by_id(session, closed)


def _held(item: ReviewItem, now: datetime) -> bool:
    expires = item.lease_expires_at
    return item.status == ReviewStatus.CLAIMED and expires is not None and expires >= now
