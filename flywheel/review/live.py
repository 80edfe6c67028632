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
from collections.abc import Iterable, Sequence
from datetime import datetime, timedelta

from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import ConflictError
from flywheel.intake import intake_recommendation
from flywheel.store import leases, records
from flywheel.store.records import Flagged
from flywheel.store.vocabulary import Triage

WINDOW = timedelta(minutes=5)
"""How long flagged answers gather before the least certain of them are queued: short enough
that an item is at most five minutes late, long enough to rank a burst against itself."""
WINDOWS_PER_HOUR = 12
LEASE = "live-review-triage"
LEASE_TTL = timedelta(minutes=2)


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
            with sessions() as session:
                answers_of_window = records.pending(session, start, after)
            for cell, answers in _by_cell(answers_of_window).items():
                decided.update(_decide(sessions, cell, start, answers, per_hour))
    finally:
        leases.release(sessions, LEASE, holder)
    return decided


def _oldest_pending_window(
    sessions: sessionmaker[Session], after: datetime | None, before: datetime
) -> datetime | None:
    with sessions() as session:
        oldest = records.oldest_pending(session, after=after, before=before)
    return None if oldest is None else window_start(oldest)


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
            spent = records.queued_of_cell(session, cell, hour, start)
            windows_left = WINDOWS_PER_HOUR - start.minute // 5
            allowance = -(-max(per_hour - spent, 0) // windows_left)
            seen = records.pairs_with_live_items(
                session, {answer.photo_sha256 for answer in answers}
            )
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
            if records.mark_triaged(session, decisions) != len(decisions):
                raise ConflictError("the window's answers were decided by another run")
            for answer_id, decision in decisions.items():
                if decision == Triage.QUEUED:
                    intake_recommendation(session, records.get_recommendation(session, answer_id))
    except ConflictError:
        return Counter()  # another run decided them first
    return Counter(decisions.values())
