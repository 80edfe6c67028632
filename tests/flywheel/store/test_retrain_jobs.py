"""Retrain jobs added, abandoned and read back, and the trigger's count of settled samples, on a
real database (SQLite file and PostgreSQL)."""

from __future__ import annotations

from datetime import timedelta
from pathlib import Path

import pytest
from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import NotFoundError
from flywheel.store import retrain_jobs, samples
from flywheel.store.database import transaction
from flywheel.store.models import RetrainJob, utc_now
from flywheel.store.photo_directory import DirectoryPhotoStore
from flywheel.store.retrain_jobs import get_job, list_jobs, settled_since_last_start
from flywheel.store.vocabulary import RetrainKind, RetrainStatus
from tests.flywheel.review.test_queue import add_sample


def add_job(session: Session, job_id: str, minutes_ago: int) -> None:
    session.add(
        RetrainJob(
            id=job_id,
            started_at=utc_now() - timedelta(minutes=minutes_ago),
            kind="incremental",
            started_by="test",
            status="promoted",
            report={},
        )
    )


def test_jobs_are_listed_newest_first_with_the_count_of_all(
    sessions: sessionmaker[Session],
) -> None:
    with sessions() as session:
        assert list_jobs(session).jobs == [] and list_jobs(session).count == 0
    with transaction(sessions) as session:
        for job_id, minutes_ago in (("older", 30), ("newest", 1), ("middle", 10)):
            add_job(session, job_id, minutes_ago)
    with sessions() as session:
        page = list_jobs(session, limit=2)
        assert [job.id for job in page.jobs] == ["newest", "middle"]
        assert page.count == 3
        assert get_job(session, "older").started_by == "test"
        with pytest.raises(NotFoundError, match="absent"):
            get_job(session, "absent")


def test_the_trigger_counts_samples_settled_since_the_last_job_started(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    photos = DirectoryPhotoStore(tmp_path / "photos")
    with transaction(sessions) as session:
        rows = [add_sample(session, photos, seed) for seed in range(4)]
        samples.set_status(session, rows[0], "canonical", actor="test", reason="before")
        samples.set_status(session, rows[1], "rejected", actor="test", reason="before")
        samples.set_status(session, rows[2], "needs_review", actor="test", reason="before")
    with sessions() as session:
        assert settled_since_last_start(session) == 2  # no job yet: every settled change counts
    with transaction(sessions) as session:
        add_job(session, "last", minutes_ago=0)
    with transaction(sessions) as session:
        samples.set_status(session, rows[2], "canonical", actor="test", reason="after")
        samples.set_status(session, rows[3], "needs_review", actor="test", reason="after")
    with sessions() as session:
        assert settled_since_last_start(session) == 1


def test_a_job_added_after_the_running_one_is_abandoned_takes_its_place_in_one_transaction(
    sessions: sessionmaker[Session],
) -> None:
    kind, running = RetrainKind.INCREMENTAL, RetrainStatus.RUNNING
    with transaction(sessions) as session:
        dead = retrain_jobs.add_job(session, kind, "worker-a", running).id
    at = utc_now()
    with transaction(sessions) as session:
        abandoned = retrain_jobs.abandon_running(session, reason="its worker died", at=at)
        retry = retrain_jobs.add_job(session, kind, "worker-a", running, retries=abandoned[0].id).id
    with sessions() as session:
        old, new = get_job(session, dead), get_job(session, retry)
        assert [job.id for job in abandoned] == [dead]
        assert (old.status, old.finished_at) == ("abandoned", at)
        assert old.report == {"abandoned": {"at": at.isoformat(), "reason": "its worker died"}}
        assert (new.status, new.retries, new.report) == ("running", dead, {})
        assert retrain_jobs.pending_status(session) == "running"
