"""Retrain jobs read back: the newest, one by id, and what changed since the last one started."""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from flywheel.errors import NotFoundError
from flywheel.store.models import RetrainJob, SampleEvent
from flywheel.store.vocabulary import SampleStatus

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
