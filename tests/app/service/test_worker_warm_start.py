"""``scanhd worker`` starts warm and puts a verdict's retrain first.

A started worker has already read the held-out samples and scored the active model on them (what
its first retrain would otherwise do first); a due refit of the consistency reference waits for
the retrain that the same change made due; SIGTERM while the worker loads ends it before its
loops start.
"""

from __future__ import annotations

import logging
import signal
import time
from pathlib import Path

import pytest
from sqlalchemy import select

from app.worker.supervised import STOP_TIMEOUT_S
from flywheel.store import check_references
from flywheel.store.database import transaction, upgrade
from flywheel.store.models import RetrainJob, Sample
from flywheel.store.vocabulary import Split
from tests import canonical
from tests.app.service.conftest import Artifact, register, role_keys, running, worker_of
from tests.app.service.worker_process import launch_worker

LOADING_WITHIN_S = 60
"""Until the worker's log says it started loading (imports on a busy 2-core machine)."""


def test_a_started_worker_has_read_the_held_out_samples_and_scored_the_active_model(
    backend: str,
    tmp_path: Path,
    model: Artifact,
    world_photos: list[Path],
    caplog: pytest.LogCaptureFixture,
) -> None:
    register(backend, model, active=model.version)
    # No retrain on count: nothing but the start itself reads the held-out samples.
    with running(
        backend, tmp_path / "data", role_keys(backend), retrain_after_samples=0
    ) as service:
        with transaction(service.state.sessions) as session:
            canonical.add_canonical_samples(
                session,
                service.state.photos,
                [path.read_bytes() for path in world_photos[:2]],
                split=Split.HOLDOUT,
            )
        worker = worker_of(service)
        scanhd_logger = logging.getLogger("scanhd")  # it does not propagate to the root
        scanhd_logger.addHandler(caplog.handler)
        try:
            worker.start()
        finally:
            scanhd_logger.removeHandler(caplog.handler)
        try:
            with service.session() as session:
                embedded = session.scalars(
                    select(Sample.image_embedding).where(Sample.split == Split.HOLDOUT)
                ).all()
        finally:
            worker.stop()
    assert len(embedded) == 2
    assert all(embedding is not None for embedding in embedded)
    [running_line] = [record for record in caplog.records if record.message == "worker running"]
    assert running_line.fields["prepared_model"] == model.version  # type: ignore[attr-defined]


def test_a_due_reference_refit_waits_for_the_retrain_the_same_samples_made_due(
    backend: str, tmp_path: Path, model: Artifact, world_photos: list[Path]
) -> None:
    register(backend, model, active=model.version)
    with running(
        backend, tmp_path / "data", role_keys(backend), retrain_after_samples=1
    ) as service:
        with transaction(service.state.sessions) as session:
            canonical.add_canonical_samples(
                session, service.state.photos, [path.read_bytes() for path in world_photos[:2]]
            )
        worker = worker_of(service)  # its loops not started: the steps run in this order here

        assert worker.reference_step() is False
        with service.session() as session:
            assert check_references.newest(session) is None
            assert session.scalar(select(RetrainJob.id)) is None
        worker.retrain_step()
        with service.session() as session:
            [finished] = session.scalars(select(RetrainJob)).all()
            assert finished.finished_at is not None, finished.status
        assert worker.reference_step() is True
        with service.session() as session:
            assert check_references.newest(session) is not None


def test_sigterm_while_the_worker_loads_ends_it_before_its_loops_start(
    tmp_path: Path, model: Artifact
) -> None:
    url = f"sqlite:///{tmp_path / 'scanhd.db'}"
    upgrade(url)
    register(url, model, active=model.version)
    log_path = tmp_path / "worker.log"
    process = launch_worker(url, tmp_path / "data", log_path)
    try:
        deadline = time.monotonic() + LOADING_WITHIN_S
        while b'"worker starting"' not in log_path.read_bytes():
            assert process.poll() is None, log_path.read_text(encoding="utf-8")
            assert time.monotonic() < deadline, "the worker never started loading"
            time.sleep(0.05)
        process.send_signal(signal.SIGTERM)
        returncode = process.wait(timeout=STOP_TIMEOUT_S)
    finally:
        process.kill()
        process.wait()
    log = log_path.read_text(encoding="utf-8")
    assert returncode == 0, log
    assert "worker stopped while starting" in log
    assert "worker running" not in log
