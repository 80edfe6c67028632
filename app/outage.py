"""One worker's record of a database outage, so that an outage is a few log lines, not a flood.

Requests, the model follower and the retrain trigger all fail while the database is down. The
first failure logs a warning with its cause; later ones are counted by source and summarised
at most every ``summary_every_s``; the first success after them logs the end once.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter

logger = logging.getLogger("scanhd.database")


class OutageLog:
    def __init__(self, summary_every_s: float) -> None:
        self._summary_every_s = summary_every_s
        self._lock = threading.Lock()
        self._started: float | None = None
        self._last_summary = 0.0
        self._failures: Counter[str] = Counter()
        self._since_summary: Counter[str] = Counter()

    def failed(self, source: str, exc: BaseException) -> None:
        """``source`` (a request, the model follower, ...) could not reach the database."""
        now = time.monotonic()
        with self._lock:
            self._failures[source] += 1
            self._since_summary[source] += 1
            if self._started is None:
                self._started = self._last_summary = now
                self._since_summary.clear()
                cause = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                logger.warning(
                    "database unavailable: %s",
                    cause or type(exc).__name__,
                    extra={"fields": {"source": source, "error": type(exc).__name__}},
                )
                return
            if now - self._last_summary < self._summary_every_s:
                return
            fields = {
                "outage_s": round(now - self._started, 1),
                "failures": dict(self._since_summary),
            }
            self._last_summary = now
            self._since_summary.clear()
        logger.warning("database still unavailable", extra={"fields": fields})

    def recovered(self) -> None:
        """The database answered again; ends the outage if one was ongoing (cheap otherwise)."""
        if self._started is None:
            return
        with self._lock:
            if self._started is None:
                return
            fields = {
                "outage_s": round(time.monotonic() - self._started, 1),
                "failures": dict(self._failures),
            }
            self._started = None
            self._failures.clear()
            self._since_summary.clear()
        logger.info("database available again", extra={"fields": fields})
