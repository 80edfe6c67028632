"""The flywheel's figures for the stats page: the queue and the verdicts over time, what each
kind of alarm was worth to the reviewers, each model version's held-out Exact per parameter and
the reviewers' corrections each retrain learned. All of it is read from the stored rows."""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections import Counter, defaultdict
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from flywheel.store.models import (
    Contribution,
    ModelVersion,
    RetrainJob,
    ReviewItem,
    Sample,
    Verdict,
    utc_now,
)
from flywheel.store.versions import active_version
from flywheel.store.vocabulary import ContributionAction, Decision

BUCKETS = (("hour", timedelta(hours=1)), ("day", timedelta(days=1)), ("week", timedelta(weeks=1)))
"""The time steps of the series over time, the finest whose points fit :data:`MAX_POINTS`."""
MAX_POINTS = 48
LABEL_KEPT = Decision.ACCEPT
"""The decision that keeps the stored label: the alarm that queued the item was false."""


@dataclass(frozen=True)
class QueuePoint:
    start: datetime
    """The start of the time step (UTC)."""
    waiting: int
    """Items not yet decided at the step's end (or now, for the current step)."""
    verdicts: dict[str, int]
    """Verdicts given during the step, by decision."""


@dataclass(frozen=True)
class AlarmFigures:
    criterion: str
    """The check or trigger that raised the alarm (an item's reason)."""
    raised: int
    """Items that carried it."""
    decided: int
    """Of those, items a reviewer gave a verdict on."""
    confirmed: int
    """Decided items whose label the reviewer revised or rejected: the alarm was right."""
    agreement: float | None
    """``confirmed`` as a percentage of ``decided``; ``None`` before the first verdict."""


@dataclass(frozen=True)
class ModelExact:
    version: str
    created_at: datetime
    active: bool
    holdout_samples: int
    """How many held-out samples the figures were measured on (the latest measurement)."""
    average: float
    """Average Exact over the parameters, in percent."""
    exact: dict[str, float]
    """Exact per parameter, in percent."""


@dataclass(frozen=True)
class RetrainFigures:
    job_id: str
    started_at: datetime
    kind: str
    version: str
    """The candidate it built."""
    promoted: bool
    corrections: int
    """Samples revised by a reviewer that the candidate learned and its parent had not."""
    learned: int
    """Every sample the candidate learned (a full retrain learns them all again)."""
    unlearned: int


@dataclass(frozen=True)
class FlywheelStats:
    step: str
    """The time step of ``queue``: hour, day or week."""
    queue: list[QueuePoint]
    alarms: list[AlarmFigures]
    models: list[ModelExact]
    """Versions measured on the held-out samples by a retrain, oldest first."""
    retrains: list[RetrainFigures]
    """Retrains that built a candidate, oldest first."""


def flywheel_stats(session: Session, now: datetime | None = None) -> FlywheelStats:
    now = now or utc_now()
    step, queue = _queue_over_time(session, now)
    return FlywheelStats(step, queue, _alarms(session), _models(session), _retrains(session))


def _queue_over_time(session: Session, now: datetime) -> tuple[str, list[QueuePoint]]:
    items = session.execute(select(ReviewItem.created_at, ReviewItem.closed_at)).all()
    verdicts = session.execute(select(Verdict.created_at, Verdict.decision)).all()
    if not items:
        return BUCKETS[0][0], []
    first = min(created for created, _ in items)
    name, width = next(
        ((name, width) for name, width in BUCKETS if (now - first) / width < MAX_POINTS),
        BUCKETS[-1],
    )
    starts = [_floor(first, name)]
    while starts[-1] + width <= now:
        starts.append(starts[-1] + width)
    created = sorted(created for created, _ in items)
    closed = sorted(closed for _, closed in items if closed is not None)
    given: list[Counter[str]] = [Counter() for _ in starts]
    for at, decision in verdicts:
        given[max(bisect_right(starts, at) - 1, 0)][decision] += 1
    points = []
    for start, counts in zip(starts, given, strict=True):
        end = min(start + width, now)
        # Created by the end and not closed before it (a step's end belongs to the next step).
        waiting = bisect_left(created, end) - bisect_left(closed, end)
        points.append(QueuePoint(start, waiting, dict(sorted(counts.items()))))
    return name, points


def _floor(moment: datetime, step: str) -> datetime:
    hour = moment.replace(minute=0, second=0, microsecond=0)
    if step == "hour":
        return hour
    day = hour.replace(hour=0)
    return day if step == "day" else day - timedelta(days=day.weekday())


def _alarms(session: Session) -> list[AlarmFigures]:
    rows = session.execute(
        select(ReviewItem.reasons, Verdict.decision).outerjoin(
            Verdict, Verdict.item_id == ReviewItem.id
        )
    ).all()
    raised: Counter[str] = Counter()
    decided: Counter[str] = Counter()
    confirmed: Counter[str] = Counter()
    for reasons, decision in rows:
        for name in {str(reason.get("name", "other")) for reason in reasons}:
            raised[name] += 1
            if decision is not None:
                decided[name] += 1
                confirmed[name] += decision != LABEL_KEPT
    return [
        AlarmFigures(
            name,
            raised[name],
            decided[name],
            confirmed[name],
            round(100.0 * confirmed[name] / decided[name], 1) if decided[name] else None,
        )
        for name in sorted(raised, key=lambda name: (-raised[name], name))
    ]


def _models(session: Session) -> list[ModelExact]:
    measured: dict[str, tuple[int, float, dict[str, float]]] = {}
    for job in session.scalars(select(RetrainJob).order_by(RetrainJob.started_at)):
        holdout = job.report.get("holdout") or {}
        exact = holdout.get("exact") or {}
        # A later retrain measures a version again, on the held-out samples of its day.
        for role, version in (("parent", job.parent_version), ("candidate", job.candidate_version)):
            if version is not None and exact.get(role):
                measured[version] = (int(holdout["samples"]), float(holdout[role]), exact[role])
    active = active_version(session)
    rows = session.execute(
        select(ModelVersion.version, ModelVersion.created_at)
        .where(ModelVersion.version.in_(measured))
        .order_by(ModelVersion.created_at, ModelVersion.version)
    ).all()
    return [
        ModelExact(version, created_at, version == active, *measured[version])
        for version, created_at in rows
    ]


def _retrains(session: Session) -> list[RetrainFigures]:
    jobs = session.scalars(
        select(RetrainJob)
        .where(RetrainJob.candidate_version.is_not(None))
        .order_by(RetrainJob.started_at)
    ).all()
    if not jobs:
        return []
    parents = dict(session.execute(select(ModelVersion.version, ModelVersion.parent)).all())
    actions: dict[str, dict[str, str]] = defaultdict(dict)
    for sample_id, version, action in session.execute(
        select(Contribution.sample_id, Contribution.model_version, Contribution.action)
        .join(Sample, Sample.id == Contribution.sample_id)
        .where(Sample.revises.is_not(None))
    ):
        actions[version][sample_id] = action
    figures = []
    for job in jobs:
        version = str(job.candidate_version)
        known = _learned(actions, parents, job.parent_version)
        changes: dict[str, Any] = job.report.get("changes") or {}
        figures.append(
            RetrainFigures(
                job.id,
                job.started_at,
                job.kind,
                version,
                job.promoted,
                sum(
                    1
                    for sample_id, action in actions[version].items()
                    if action == ContributionAction.LEARNED and sample_id not in known
                ),
                int(changes.get("learned", 0)),
                int(changes.get("unlearned", 0)),
            )
        )
    return figures


def _learned(
    actions: dict[str, dict[str, str]], parents: dict[str, str | None], version: str | None
) -> set[str]:
    """The samples ``version`` holds learned: each one's latest action along its lineage."""
    latest: dict[str, str] = {}
    seen: set[str] = set()
    while version is not None and version not in seen:
        seen.add(version)
        for sample_id, action in actions.get(version, {}).items():
            latest.setdefault(sample_id, action)
        version = parents.get(version)
    return {
        sample_id for sample_id, action in latest.items() if action == ContributionAction.LEARNED
    }
