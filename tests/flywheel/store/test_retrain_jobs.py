"""Retrain jobs read back, and the trigger's count of settled samples, on a real database
(SQLite file and PostgreSQL)."""

from __future__ import annotations

from datetime import timedelta
from pathlib import Path

import pytest
from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import NotFoundError
from flywheel.store import samples
from flywheel.store.database import transaction
from flywheel.store.models import RetrainJob, utc_now
from flywheel.store.photo_directory import DirectoryPhotoStore
from flywheel.store.retrain_jobs import get_job, list_jobs, settled_since_last_start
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
