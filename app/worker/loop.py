"""``scanhd worker``: the one process that fits and decides in the background, off the web workers.

It takes its work from the database: the retrain jobs the service queued (one at a time across
every worker, under the ``retrain`` lease), the retrain trigger's policy (an incremental retrain
once enough samples changed, a full one after an incremental that could not unlearn), the
consistency reference (refitted and stored whenever the canonical samples changed) and the live
review triage. The web workers only serve, queue jobs and load what this process stored: the
promoted model through the registry's poll, the reference through the checker's. On PostgreSQL a
queued retrain or a sample becoming canonical or rejected wakes the retrain loop at once
(:mod:`flywheel.store.notifications`); the poll stays as the fallback, and is all SQLite has.

It runs with one BLAS thread, and what nobody waits for (full retrains, the reference's fits,
the triage) at a lower CPU priority, so those take the cores the web workers leave idle; an
incremental retrain, which a reviewer's verdict waits for, runs at the web workers' own.
Before its loops start it loads the encoder and warms the incremental gate up for the active
model (``worker running`` in its log says it is warm), so the first verdict after a start costs
what a later one does; SIGTERM meanwhile ends it at once. Later, SIGTERM puts a running retrain
back in the queue and ends the process; a worker killed outright leaves its job ``running``
until the lease expires (``SCANHD_RETRAIN_TAKEOVER_SECONDS`` after its last heartbeat), then
the next worker marks it ``abandoned`` and runs a retry. While the database is unreachable each
loop backs off (doubling its wait up to ``BACKOFF_MAX_S``) and reports to the
:class:`OutageLog`.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import signal
import socket
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future

from threadpoolctl import threadpool_limits

from app.following import Follower
from app.middleware.observability import configure_logging
from app.process_state import ProcessState, build_process_state
from app.settings import Settings, get_settings
from app.worker.live_reviews import LiveReviewTriage
from flywheel.errors import ConflictError
from flywheel.retraining import Retrainer, Started, claim, enqueue, requeue
from flywheel.review.store_checks import StoreChecker
from flywheel.store.models import RetrainJob
from flywheel.store.notifications import RETRAIN_CHANNEL
from flywheel.store.retrain_jobs import settled_since_last_start
from flywheel.store.vocabulary import RetrainKind
from scanhd.encoders.cache import EmbeddingCache

logger = logging.getLogger("scanhd.worker")

POLL_S = 1.0
"""How often the worker looks for a queued retrain, a due one and a changed canonical set."""
BACKOFF_MAX_S = 30.0
"""Longest wait between a loop's attempts while they fail: a retrain that starts 30 s late loses
nothing."""
NICENESS = 10
"""The background work's CPU priority below the web workers': a fit must not slow their
answers."""


def lower_priority() -> None:
    """Run the calling thread, and the threads it starts, at :data:`NICENESS` (on Linux a nice
    value belongs to a thread, so the rest of the process keeps its own)."""
    with contextlib.suppress(OSError):
        os.nice(NICENESS)


class FlywheelWorker:
    """The worker's loops, each in a thread of its own; :meth:`stop` ends them."""

    def __init__(self, base: ProcessState) -> None:
        self._base = base
        self._settings = base.settings
        self._name = f"worker {socket.gethostname()}:{os.getpid()}"
        self._policy = self._settings.retrain_policy()
        self.retrainer = Retrainer(
            base.sessions,
            base.encoder,
            base.profile,
            base.photos,
            self._policy,
            cache=EmbeddingCache(self._settings.embeddings_dir(), base.encoder),
        )
        self.checker = StoreChecker(base.sessions, base.encoder, base.profile, base.photos)
        self.triage = LiveReviewTriage(base.sessions, self._settings.review_live_per_hour)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._current: Started | None = None
        self._last_finished = time.monotonic()
        self._loops: list[Follower] = []

    def start(self) -> None:
        """Warm up, then start the loops: ``worker running`` in the log says it is warm."""
        warmed_from = time.monotonic()
        prepared = self.warm_up()
        self._loops = [
            # At the web workers' priority: a verdict waits for its incremental retrain.
            self._loop("retrain", self.retrain_step, POLL_S, RETRAIN_CHANNEL),
            self._loop("consistency reference", self.reference_step, POLL_S, background=True),
            self._loop(
                "live review triage",
                self.triage.run,
                self._settings.review_live_poll_seconds,
                background=True,
            ),
        ]
        for follower in self._loops:
            follower.start()
        logger.info(
            "worker running",
            extra={
                "fields": {
                    "worker": self._name,
                    "prepared_model": prepared,
                    "warm_up_s": round(time.monotonic() - warmed_from, 2),
                }
            },
        )

    def warm_up(self) -> str | None:
        """Prepare the incremental gate for the active model (:meth:`Retrainer.warm_up`); the
        version prepared. A failure is logged, not raised: the first retrain then starts cold
        (and reports the same failure if it is real), the other loops run meanwhile."""
        try:
            return self.retrainer.warm_up()
        except Exception:
            logger.exception("warm-up failed; the first retrain starts cold")
            return None

    def stop(self) -> None:
        """End the loops; a retrain in progress goes back to the queue for the next worker."""
        self._stop.set()
        with self._lock:
            started, self._current = self._current, None
        if started is not None:
            requeue(self._base.sessions, started)
            logger.info("retrain job %s returned to the queue", started.job_id)
        for follower in self._loops:
            # A retrain cut short this way can store nothing; its thread is not waited for.
            follower.stop()

    def retrain_step(self) -> None:
        """Run the next queued retrain (queueing one first when the trigger's policy says so)."""
        started = claim(self._base.sessions, self._policy, self._name)
        if started is None and self._due():
            with contextlib.suppress(ConflictError):  # one is queued or running already
                enqueue(self._base.sessions, RetrainKind.INCREMENTAL, "auto")
            started = claim(self._base.sessions, self._policy, self._name)
        if started is None:
            return
        with self._lock:
            if self._stop.is_set():
                requeue(self._base.sessions, started)
                return
            self._current = started
        job = self._execute(started)
        with self._lock:
            self._current = None
        self._last_finished = time.monotonic()
        logger.info(
            "retrain finished",
            extra={
                "fields": {"job": job.id, "status": job.status, "version": job.candidate_version}
            },
        )
        if job.kind == RetrainKind.INCREMENTAL and job.report.get("changes", {}).get(
            "needs_full_retrain"
        ):
            # Rejected samples learned inside a full fit have no recorded contribution to
            # subtract; the correction is served now, and a full fit removes them next.
            try:
                enqueue(
                    self._base.sessions, RetrainKind.FULL, "auto: rejected samples from a full fit"
                )
            except ConflictError:
                logger.info("a full retrain is due; another retrain is queued or running")

    def reference_step(self) -> bool:
        """Refit the consistency reference when the canonical samples changed; whether a fit
        ran. Not while a retrain of this worker runs or is due: a verdict makes both due, and
        the retrain it waits for (about a second) goes before the refit (minutes)."""
        if self._current is not None or self._due():
            return False
        return self.checker.update_reference()

    def _execute(self, started: Started) -> RetrainJob:
        """Run a claimed retrain; a full one in a thread of its own at :data:`NICENESS` (a
        thread's nice value cannot be lowered again, and an incremental one, which a verdict
        waits for, runs at the web workers' priority)."""
        if started.kind != RetrainKind.FULL:
            return self.retrainer.execute(started)
        outcome: Future[RetrainJob] = Future()

        def run() -> None:
            lower_priority()
            try:
                outcome.set_result(self.retrainer.execute(started))
            except BaseException as exc:
                outcome.set_exception(exc)

        # A daemon, as the loops are: a stopping worker does not wait for a fit it requeued.
        threading.Thread(target=run, name="full retrain", daemon=True).start()
        return outcome.result()

    def _loop(
        self,
        name: str,
        step: Callable[[], object],
        every: float,
        *channels: str,
        background: bool = False,
    ) -> Follower:
        """A loop of this worker: stopped with it, backing off while it fails, at
        :data:`NICENESS` when ``background``."""
        return Follower(
            name,
            step,
            every,
            self._base.engine,
            self._base.outage,
            *channels,
            stop=self._stop,
            backoff_max_s=BACKOFF_MAX_S,
            prepare_thread=lower_priority if background else None,
        )

    def _due(self) -> bool:
        settings = self._settings
        if not (settings.retrain_after_samples or settings.retrain_every_minutes):
            return False
        pending = self._pending_changes()
        if not pending:
            return False
        if settings.retrain_after_samples and pending >= settings.retrain_after_samples:
            return True
        period = settings.retrain_every_minutes * 60
        return bool(period) and time.monotonic() - self._last_finished >= period

    def _pending_changes(self) -> int:
        """Samples that became canonical or rejected since the last retrain started."""
        with self._base.sessions() as session:
            return settled_since_last_start(session)


class StopRequested(BaseException):
    """SIGTERM or SIGINT while the worker starts; a BaseException, so that no handler of
    ordinary errors on the way (the warm-up's) keeps the worker starting."""


def run_worker(settings: Settings, *, stop_with_parent: bool = False) -> None:
    """``scanhd worker``: run until SIGTERM or SIGINT (or, as ``scanhd serve``'s child, until
    that parent is gone, even killed outright)."""
    configure_logging(settings.log_level)
    parent = os.getppid()
    stopping = threading.Event()
    starting = True

    def on_signal(*_: object) -> None:
        stopping.set()
        if starting:
            # Loading the encoder and warming up hold nothing another worker needs: stop now,
            # not once they are done (the signal is handled between this thread's bytecodes).
            raise StopRequested

    for number in (signal.SIGTERM, signal.SIGINT):
        signal.signal(number, on_signal)
    logger.info("worker starting")
    with threadpool_limits(limits=1, user_api="blas"):
        try:
            base = build_process_state(settings)
            worker = FlywheelWorker(base)
            worker.start()
            starting = False
        except StopRequested:
            logger.info("worker stopped while starting")
            return
        while not stopping.wait(1.0):
            if stop_with_parent and os.getppid() != parent:
                logger.warning("scanhd serve is gone; the worker stops")
                break
        worker.stop()
        base.engine.dispose()
    logger.info("worker stopped")


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m app.worker.loop", description=__doc__)
    parser.add_argument(
        "--stop-with-parent", action="store_true", help="stop when the parent process ends"
    )
    arguments = parser.parse_args(argv)
    run_worker(get_settings(), stop_with_parent=arguments.stop_with_parent)


if __name__ == "__main__":
    main()
