"""The retrain queue on both databases: at most one job queued or running, whatever races; one
claimer at a time; a stopping worker's job back in the queue; a dead worker's job retried once."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from datetime import timedelta
from typing import TypeVar

import pytest
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import ConflictError
from flywheel.retraining import RETRAIN_LEASE, RetrainPolicy, Started, claim, enqueue, requeue
from flywheel.store import leases
from flywheel.store.database import make_engine, session_factory, transaction
from flywheel.store.models import RetrainJob

QUICK = RetrainPolicy(heartbeat=timedelta(seconds=0.1), takeover=timedelta(seconds=0.5))
Result = TypeVar("Result")


@pytest.fixture
def sessions(backend: str) -> Iterator[sessionmaker[Session]]:
    engine = make_engine(backend)
    try:
        yield session_factory(engine)
    finally:
        engine.dispose()


def at_once(count: int, action: Callable[[], Result]) -> list[Result | Exception]:
    """``action`` in ``count`` threads released together; each one's result or error."""
    barrier = threading.Barrier(count)
    results: list[Result | Exception] = [RuntimeError("not run")] * count

    def run(index: int) -> None:
        barrier.wait()
        try:
            results[index] = action()
        except Exception as error:
            results[index] = error

    threads = [threading.Thread(target=run, args=(index,)) for index in range(count)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return results


def jobs(sessions: sessionmaker[Session]) -> list[RetrainJob]:
    with sessions() as session:
        return list(session.scalars(select(RetrainJob).order_by(RetrainJob.started_at)))


def test_of_requests_at_once_one_is_queued_and_the_others_conflict(
    sessions: sessionmaker[Session],
) -> None:
    results = at_once(6, lambda: enqueue(sessions, "incremental", "ops"))
    queued = [result for result in results if isinstance(result, str)]
    assert len(queued) == 1, results
    assert all(isinstance(result, ConflictError) for result in results if result not in queued)
    assert [(job.id, job.status) for job in jobs(sessions)] == [(queued[0], "queued")]
    with pytest.raises(ConflictError, match="already queued"):
        enqueue(sessions, "full", "ops")


def test_the_database_refuses_a_second_pending_job_whoever_writes_it(
    sessions: sessionmaker[Session],
) -> None:
    enqueue(sessions, "incremental", "ops")
    with pytest.raises(IntegrityError), transaction(sessions) as session:
        session.add(RetrainJob(kind="full", started_by="elsewhere", status="running", report={}))


def test_two_workers_claiming_at_once_run_one_job(sessions: sessionmaker[Session]) -> None:
    job_id = enqueue(sessions, "full", "ops")
    claims = at_once(4, lambda: claim(sessions, QUICK, "worker"))
    started = [result for result in claims if isinstance(result, Started)]
    assert claims.count(None) == 3 and len(started) == 1, claims
    try:
        assert (started[0].job_id, started[0].kind) == (job_id, "full")
        [job] = jobs(sessions)
        assert job.status == "running"
        assert claim(sessions, QUICK, "another worker") is None  # while its heartbeat beats
        time.sleep(3 * QUICK.takeover.total_seconds())
        assert claim(sessions, QUICK, "another worker") is None
    finally:
        started[0].heartbeat.stop()


def test_a_stopping_worker_puts_its_job_back_for_the_next(sessions: sessionmaker[Session]) -> None:
    job_id = enqueue(sessions, "incremental", "ops")
    started = claim(sessions, QUICK, "stopping worker")
    assert started is not None
    requeue(sessions, started)
    [job] = jobs(sessions)
    assert job.status == "queued" and "requeued" in job.report
    assert leases.held(sessions, RETRAIN_LEASE) is None  # the next worker need not wait
    again = claim(sessions, QUICK, "next worker")
    assert again is not None and again.job_id == job_id
    again.heartbeat.stop()


def test_a_dead_workers_job_is_abandoned_and_retried_once(sessions: sessionmaker[Session]) -> None:
    doomed = enqueue(sessions, "full", "ops")
    dead = claim(sessions, QUICK, "killed worker")
    assert dead is not None
    dead.heartbeat.stop()  # as if killed: no renewal, no release
    assert claim(sessions, QUICK, "next worker") is None  # its lease has not expired yet
    time.sleep(QUICK.takeover.total_seconds() + 0.2)

    retry = claim(sessions, QUICK, "next worker")
    assert retry is not None and retry.kind == "full"
    retry.heartbeat.stop()  # killed again
    by_id = {job.id: job for job in jobs(sessions)}
    assert by_id[doomed].status == "abandoned"
    assert by_id[doomed].report["retried_by"] == retry.job_id
    assert "next worker" in by_id[doomed].report["abandoned"]["reason"]
    assert (by_id[retry.job_id].status, by_id[retry.job_id].retries) == ("running", doomed)

    time.sleep(QUICK.takeover.total_seconds() + 0.2)
    # A retry that died too is abandoned without another retry; the queue is free again.
    assert claim(sessions, QUICK, "third worker") is None
    statuses = {job.id: job.status for job in jobs(sessions)}
    assert statuses == {doomed: "abandoned", retry.job_id: "abandoned"}
    assert enqueue(sessions, "incremental", "ops")
