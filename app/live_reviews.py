"""The live review triage of one worker: a background thread, never the request path.

A request stores its flagged answer as pending and returns; this thread decides it once its
window has closed (:mod:`flywheel.review.live`) and counts the answers kept out of the queue.
Answers pending when a worker is killed are decided by the next run of any worker.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
from collections import Counter
from datetime import datetime

from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from app.observability import LIVE_ANSWERS_NOT_QUEUED
from app.outage import OutageLog
from flywheel.review.live import BUDGET, DUPLICATE, triage
from flywheel.store.models import utc_now

logger = logging.getLogger("scanhd.flywheel")


class LiveReviewTriage:
    def __init__(
        self,
        sessions: sessionmaker[Session],
        per_hour: int,
        poll_seconds: float,
        outage: OutageLog,
    ) -> None:
        self._sessions = sessions
        self._per_hour = per_hour
        self._poll_seconds = poll_seconds
        self._outage = outage
        self._holder = f"{socket.gethostname()}:{os.getpid()}"
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        for reason in (BUDGET, DUPLICATE):
            LIVE_ANSWERS_NOT_QUEUED.labels(reason)  # exported as 0 before the first one

    def run(self, now: datetime | None = None) -> Counter[str]:
        """Decide the pending answers of the windows closed by ``now``; the decisions by kind."""
        decided = triage(
            self._sessions, per_hour=self._per_hour, now=now or utc_now(), holder=self._holder
        )
        for reason in (BUDGET, DUPLICATE):
            if decided[reason]:
                LIVE_ANSWERS_NOT_QUEUED.labels(reason).inc(decided[reason])
        return decided

    def start(self) -> None:
        self._thread = threading.Thread(target=self._loop, name="live-review-triage", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=30)

    def _loop(self) -> None:
        while not self._stop.wait(self._poll_seconds):
            try:
                self.run()
            except SQLAlchemyError as exc:
                self._outage.failed("live review triage", exc)
                continue
            except Exception:
                logger.exception("live review triage failed")
                continue
            self._outage.recovered()
