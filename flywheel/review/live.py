"""Which flagged live answers become review items: a budget per cell and clock hour.

A flagged answer is stored ``pending`` with its request and decided here later, in a worker's
background thread. Answers are judged in windows of :data:`WINDOW`: once a window has closed,
each cell's pending answers of it are ranked least certain first; an answer whose (photo,
instruction) already has a live item, or repeats one ranked before it, is a ``duplicate``; the
others become items up to the window's allowance and the rest are over ``budget``. The
allowance is what is left of the cell's budget for the clock hour (UTC) shared evenly over the
hour's windows still to come, rounded up. So a burst of confident answers takes at most
ceil(N / 12) of an hour's N in its window, what quiet windows leave carries over to later ones,
and an hour never queues more than N of a cell's answers.

Each (window, cell) is decided in one transaction whose updates are conditional on its answers
still being pending: a worker killed mid-run leaves them pending for the next run (of any
worker), and no answer is decided twice. A lease lets one run at a time spend a cell's budget.
"""

from __future__ import annotations

import time
from collections import Counter, defaultdict
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import ConflictError
from flywheel.intake import intake_recommendation
from flywheel.store import leases
from flywheel.store.models import RecommendationRecord, ReviewItem
from flywheel.store.vocabulary import ReviewSource, Triage

WINDOW = timedelta(minutes=5)
"""How long flagged answers gather before the least certain of them are queued: short enough
that an item is at most five minutes late, long enough to rank a burst against itself."""
WINDOWS_PER_HOUR = 12
LEASE = "live-review-triage"
LEASE_TTL = timedelta(minutes=2)
CHUNK = 500
"""Ids per ``IN`` list (SQLite's bound-parameter limit)."""


@dataclass(frozen=True)
class Flagged:
    id: str
    cell_id: str | None
    photo_sha256: str
    instruction: str
    uncertainty: float
    created_at: datetime

    @property
    def pair(self) -> tuple[str, str]:
        return self.photo_sha256, self.instruction


def window_start(at: datetime) -> datetime:
    return at.replace(minute=at.minute - at.minute % 5, second=0, microsecond=0)


def triage(
    sessions: sessionmaker[Session], *, per_hour: int, now: datetime, holder: str
) -> Counter[Triage]:
    """Decide the pending answers of every window closed by ``now``; the decisions by kind.

    Nothing is decided (an empty count) while another run holds the lease.
    """
    decided: Counter[Triage] = Counter()
    if not leases.acquire(sessions, LEASE, holder, LEASE_TTL):
        return decided
    deadline = time.monotonic() + LEASE_TTL.total_seconds() / 2
    try:
        after: datetime | None = None
        open_window = window_start(now)
        while time.monotonic() < deadline:
            start = _oldest_pending_window(sessions, after, open_window)
            if start is None:
                break
            after = start + WINDOW
            for cell, answers in _by_cell(_pending(sessions, start, after)).items():
                decided.update(_decide(sessions, cell, start, answers, per_hour))
    finally:
        leases.release(sessions, LEASE, holder)
    return decided


def _oldest_pending_window(
    sessions: sessionmaker[Session], after: datetime | None, before: datetime
) -> datetime | None:
    query = select(func.min(RecommendationRecord.created_at)).where(
        RecommendationRecord.review_triage == Triage.PENDING,
        RecommendationRecord.created_at < before,
    )
    if after is not None:
        query = query.where(RecommendationRecord.created_at >= after)
    with sessions() as session:
        oldest = session.scalar(query)
    return None if oldest is None else window_start(oldest)


def _pending(sessions: sessionmaker[Session], start: datetime, end: datetime) -> list[Flagged]:
    record = RecommendationRecord
    with sessions() as session:
        rows = session.execute(
            select(
                record.id,
                record.cell_id,
                record.photo_sha256,
                record.instruction,
                record.review_uncertainty,
                record.created_at,
            ).where(
                record.review_triage == Triage.PENDING,
                record.created_at >= start,
                record.created_at < end,
            )
        ).all()
    return [Flagged(*row) for row in rows]


def _by_cell(answers: Iterable[Flagged]) -> dict[str | None, list[Flagged]]:
    cells: dict[str | None, list[Flagged]] = defaultdict(list)
    for answer in answers:
        cells[answer.cell_id].append(answer)
    return cells


def _decide(
    sessions: sessionmaker[Session],
    cell: str | None,
    start: datetime,
    answers: Sequence[Flagged],
    per_hour: int,
) -> Counter[Triage]:
    """Queue the least certain of one cell's answers of the window at ``start``."""
    hour = start.replace(minute=0)
    try:
        with sessions() as session, session.begin():
            spent = session.scalar(
                select(func.count())
                .select_from(RecommendationRecord)
                .where(
                    _of_cell(cell),
                    RecommendationRecord.review_triage == Triage.QUEUED,
                    RecommendationRecord.created_at >= hour,
                    RecommendationRecord.created_at < start,
                )
            )
            windows_left = WINDOWS_PER_HOUR - start.minute // 5
            allowance = -(-max(per_hour - (spent or 0), 0) // windows_left)
            seen = _pairs_with_live_items(session, {answer.photo_sha256 for answer in answers})
            decisions: dict[str, Triage] = {}
            for answer in sorted(answers, key=lambda a: (-a.uncertainty, a.created_at, a.id)):
                if answer.pair in seen:
                    decisions[answer.id] = Triage.DUPLICATE
                    continue
                seen.add(answer.pair)
                if allowance > 0:
                    decisions[answer.id] = Triage.QUEUED
                    allowance -= 1
                else:
                    decisions[answer.id] = Triage.BUDGET
            _record(session, decisions)
            for answer_id, decision in decisions.items():
                if decision == Triage.QUEUED:
                    intake_recommendation(session, session.get_one(RecommendationRecord, answer_id))
    except ConflictError:
        return Counter()  # another run decided them first
    return Counter(decisions.values())


def _of_cell(cell: str | None) -> Any:
    column = RecommendationRecord.cell_id
    return column.is_(None) if cell is None else column == cell


def _pairs_with_live_items(session: Session, photos: set[str]) -> set[tuple[str, str]]:
    pairs: set[tuple[str, str]] = set()
    for chunk in _chunks(sorted(photos)):
        rows = session.execute(
            select(RecommendationRecord.photo_sha256, RecommendationRecord.instruction)
            .join(ReviewItem, ReviewItem.recommendation_id == RecommendationRecord.id)
            .where(
                ReviewItem.source == ReviewSource.LIVE, RecommendationRecord.photo_sha256.in_(chunk)
            )
        ).all()
        pairs.update((photo, instruction) for photo, instruction in rows)
    return pairs


def _record(session: Session, decisions: dict[str, Triage]) -> None:
    """Mark each answer with its decision, if it is still pending (else ConflictError)."""
    by_decision: dict[Triage, list[str]] = defaultdict(list)
    for answer_id, decision in decisions.items():
        by_decision[decision].append(answer_id)
    changed = 0
    for decision, ids in by_decision.items():
        for chunk in _chunks(ids):
            result = session.execute(
                update(RecommendationRecord)
                .where(
                    RecommendationRecord.id.in_(chunk),
                    RecommendationRecord.review_triage == Triage.PENDING,
                )
                .values(review_triage=decision)
                .execution_options(synchronize_session=False)
            )
            changed += result.rowcount  # type: ignore[attr-defined]
    if changed != len(decisions):
        raise ConflictError("the window's answers were decided by another run")


def _chunks(values: Sequence[str]) -> Iterator[Sequence[str]]:
    for offset in range(0, len(values), CHUNK):
        yield values[offset : offset + CHUNK]
