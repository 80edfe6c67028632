"""The live review triage: run by ``scanhd worker`` (:mod:`app.worker.loop`), never the
request path.

A request stores its flagged answer as pending and returns; the worker decides it once its
window has closed (:mod:`flywheel.review.live`) and counts the answers kept out of the queue.
Answers pending when a worker is killed are decided by the next run of any worker.
"""

from __future__ import annotations

import os
import socket
from collections import Counter
from datetime import datetime

from sqlalchemy.orm import Session, sessionmaker

from app.middleware.observability import LIVE_ANSWERS_NOT_QUEUED
from flywheel.review.live import triage
from flywheel.store.models import utc_now
from flywheel.store.vocabulary import Triage


class LiveReviewTriage:
    def __init__(self, sessions: sessionmaker[Session], per_hour: int) -> None:
        self._sessions = sessions
        self._per_hour = per_hour
        self._holder = f"{socket.gethostname()}:{os.getpid()}"
        for reason in (Triage.BUDGET, Triage.DUPLICATE):
            LIVE_ANSWERS_NOT_QUEUED.labels(reason)  # exported as 0 before the first one

    def run(self, now: datetime | None = None) -> Counter[Triage]:
        """Decide the pending answers of the windows closed by ``now``; the decisions by kind."""
        decided = triage(
            self._sessions, per_hour=self._per_hour, now=now or utc_now(), holder=self._holder
        )
        for reason in (Triage.BUDGET, Triage.DUPLICATE):
            if decided[reason]:
                LIVE_ANSWERS_NOT_QUEUED.labels(reason).inc(decided[reason])
        return decided
