"""Retrain jobs: the newest, one by id, what changed since the last one started, the pending
job's rows as the retrain queue reads and locks them, and the jobs it adds and abandons."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from flywheel.errors import NotFoundError
from flywheel.store.models import RetrainJob, SampleEvent, new_id
from flywheel.store.vocabulary import (
    PENDING_RETRAIN_STATUSES,
    RetrainKind,
    RetrainStatus,
    SampleStatus,
)

SETTLED = (SampleStatus.CANONICAL, SampleStatus.REJECTED)
"""The statuses whose samples a retrain learns or unlearns."""


@dataclass(frozen=True)
class RetrainJobPage:
    jobs: list[RetrainJob]
    count: int
    """How many jobs there are in all."""


def list_jobs(session: Session, *, limit: int = 20) -> RetrainJobPage:
    """The ``limit`` newest jobs, newest first, and the count of all."""
    jobs = session.scalars(
        select(RetrainJob).order_by(RetrainJob.started_at.desc()).limit(limit)
    ).all()
    count = session.scalar(select(func.count()).select_from(RetrainJob)) or 0
    return RetrainJobPage(list(jobs), count)


def get_job(session: Session, job_id: str) -> RetrainJob:
    """The job; :class:`NotFoundError` when there is none of that id."""
    job = session.get(RetrainJob, job_id)
    if job is None:
        raise NotFoundError("retrain job", job_id)
    return job


def settled_since_last_start(session: Session) -> int:
    """Status changes to canonical or rejected since the newest job started (all of them when
    no job ever started): what the retrain trigger counts."""
    since = session.scalar(select(func.max(RetrainJob.started_at)))
    query = select(SampleEvent.changes).where(SampleEvent.action == "status")
    if since is not None:
        query = query.where(SampleEvent.at > since)
    return sum(1 for change in session.scalars(query) if change["status"][1] in SETTLED)


def pending_status(session: Session) -> RetrainStatus | None:
    """The status of the queued or running job, if there is one."""
    return session.scalar(
        select(RetrainJob.status).where(RetrainJob.status.in_(PENDING_RETRAIN_STATUSES))
    )


def has_queued(session: Session) -> bool:
    """Whether a job waits in the queue."""
    found = session.scalar(select(RetrainJob.id).where(RetrainJob.status == RetrainStatus.QUEUED))
    return found is not None


def lock_job(session: Session, job_id: str) -> RetrainJob | None:
    """The job, its row locked until the transaction ends (``None`` when there is none)."""
    return session.get(RetrainJob, job_id, with_for_update=True)


def lock_running(session: Session) -> list[RetrainJob]:
    """Every ``running`` job, their rows locked until the transaction ends."""
    return list(
        session.scalars(
            select(RetrainJob).where(RetrainJob.status == RetrainStatus.RUNNING).with_for_update()
        )
    )


def lock_oldest_queued(session: Session) -> RetrainJob | None:
    """The job queued first, its row locked until the transaction ends, if one is queued."""
    return session.scalars(
        select(RetrainJob)
        .where(RetrainJob.status == RetrainStatus.QUEUED)
        .order_by(RetrainJob.started_at)
        .limit(1)
        .with_for_update()
    ).first()


def add_job(
    session: Session,
    kind: RetrainKind,
    started_by: str,
    status: RetrainStatus,
    *,
    retries: str | None = None,
) -> RetrainJob:
    """A new job, ``queued`` or ``running`` (``retries``: the abandoned job it runs again); the
    one-pending index refuses it when the transaction writes it if another job is pending."""
    job = RetrainJob(
        id=new_id(), kind=kind, started_by=started_by, status=status, report={}, retries=retries
    )
    session.add(job)
    return job


def abandon_running(session: Session, *, reason: str, at: datetime) -> list[RetrainJob]:
    """Mark every ``running`` job (:func:`lock_running`) abandoned at ``at`` for ``reason``, and
    write it now: the abandoned jobs leave the one-pending index before a new job enters it."""
    jobs = lock_running(session)
    for job in jobs:
        job.status, job.finished_at = RetrainStatus.ABANDONED, at
        job.report = {**job.report, "abandoned": {"at": at.isoformat(), "reason": reason}}
    session.flush()
    return jobs
