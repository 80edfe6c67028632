"""The flywheel inside a service worker: checks for new triplets and background retraining.

Retraining never runs on a request thread: a request only takes the database lease (so a
second request gets 409 at once, on any replica) and a background thread does the work. When
the candidate is promoted, this worker swaps to it immediately; the others follow through the
registry's poll. While the database is unreachable the trigger backs off (doubling its wait up
to ``TRIGGER_BACKOFF_MAX_S``) and reports to the worker's :class:`OutageLog` instead of logging
each attempt.
"""

from __future__ import annotations

import logging
import threading
import time

from sqlalchemy import func, select
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from app.outage import OutageLog
from app.registry import ModelRegistry
from app.settings import Settings
from flywheel.errors import ConflictError
from flywheel.retraining import Kind, Retrainer, Started
from flywheel.review.refiner import KnowledgeRefiner, Refiner
from flywheel.review.store_checks import StoreChecker
from flywheel.review.verdicts import CheckSample
from flywheel.store.models import RetrainJob, SampleEvent
from flywheel.store.photos import PhotoStore
from scanhd.encoders.base import Encoder
from scanhd.profile import SensorProfile

logger = logging.getLogger("scanhd.flywheel")

TRIGGER_POLL_S = 1.0
TRIGGER_BACKOFF_MAX_S = 30.0
"""Longest wait between the trigger's attempts while they fail: an outage's end is noticed by
the model follower at once, and a retrain that starts 30 s late loses nothing."""


class FlywheelRuntime:
    def __init__(
        self,
        sessions: sessionmaker[Session],
        encoder: Encoder,
        profile: SensorProfile,
        photos: PhotoStore,
        registry: ModelRegistry,
        settings: Settings,
        checker: StoreChecker,
        outage: OutageLog,
    ) -> None:
        self._sessions = sessions
        self._outage = outage
        self._settings = settings
        self._registry = registry
        self.checker = checker
        self.check_sample: CheckSample = checker.check_sample
        self.refiner: Refiner = KnowledgeRefiner(profile)
        self.retrainer = Retrainer(
            sessions,
            encoder,
            profile,
            photos,
            settings.retrain_policy(),
            on_promote=registry.install,
        )
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._last_finished = time.monotonic()

    def request_retrain(self, kind: Kind, actor: str) -> str:
        """Start a retrain in the background; returns its job id (ConflictError if one runs)."""
        started = self.retrainer.begin(kind, actor)
        thread = threading.Thread(
            target=self._execute, args=(started,), name="retrain", daemon=True
        )
        thread.start()
        self._threads = [t for t in self._threads if t.is_alive()] + [thread]
        return started.job_id

    def changed(self) -> None:
        """Samples changed status: let the trigger thread look at the retrain policy now."""
        self._wake.set()

    def start(self) -> None:
        if self._settings.retrain_after_samples or self._settings.retrain_every_minutes:
            thread = threading.Thread(target=self._trigger, name="retrain-trigger", daemon=True)
            thread.start()
            self._threads.append(thread)

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        for thread in self._threads:
            thread.join(timeout=30)

    def _execute(self, started: Started) -> None:
        job = self.retrainer.execute(started)
        self._last_finished = time.monotonic()
        if job.promoted:
            self.checker.refresh()  # judge new triplets against what is canonical now
        logger.info(
            "retrain finished",
            extra={
                "fields": {"job": job.id, "status": job.status, "version": job.candidate_version}
            },
        )
        if job.kind == "incremental" and job.report.get("changes", {}).get("needs_full_retrain"):
            # Rejected samples learned inside a full fit have no recorded contribution to
            # subtract; the correction is served now, and a full fit removes them next.
            try:
                self.request_retrain("full", "auto: rejected samples from a full fit")
            except ConflictError:
                logger.info("a full retrain is due; another retrain is running")

    def _trigger(self) -> None:
        backoff = 0.0
        while not self._stop.is_set():
            if backoff:
                self._stop.wait(backoff)  # a wake-up does not cut a backoff short
            else:
                self._wake.wait(TRIGGER_POLL_S)
            self._wake.clear()
            if self._stop.is_set():
                return
            try:
                if self._due():
                    self.request_retrain("incremental", "auto")
            except ConflictError:
                pass
            except SQLAlchemyError as exc:
                self._outage.failed("retrain trigger", exc)
                backoff = min(2 * backoff or TRIGGER_POLL_S, TRIGGER_BACKOFF_MAX_S)
                continue
            except Exception:
                logger.exception("automatic retrain could not start")
                backoff = min(2 * backoff or TRIGGER_POLL_S, TRIGGER_BACKOFF_MAX_S)
                continue
            self._outage.recovered()
            backoff = 0.0

    def _due(self) -> bool:
        pending = self._pending_changes()
        if not pending:
            return False
        if self._settings.retrain_after_samples and pending >= self._settings.retrain_after_samples:
            return True
        period = self._settings.retrain_every_minutes * 60
        return bool(period) and time.monotonic() - self._last_finished >= period

    def _pending_changes(self) -> int:
        """Samples that became canonical or rejected since the last retrain started."""
        with self._sessions() as session:
            since = session.scalar(select(func.max(RetrainJob.started_at)))
            query = select(SampleEvent.changes).where(SampleEvent.action == "status")
            if since is not None:
                query = query.where(SampleEvent.at > since)
            changes = session.scalars(query).all()
        return sum(1 for change in changes if change["status"][1] in ("canonical", "rejected"))
