"""A process's view of what other processes write: a thread per thing it follows.

Each :class:`Follower` calls its ``step`` in a daemon thread of its own, every poll interval
and, on PostgreSQL, as soon as one of its channels is notified. A web worker follows the active
model and the checks reference this way, ``scanhd worker`` its retrain queue, the reference's
refits and the live-review triage. Things are followed in separate threads so that a slow one
never holds up another: loading a new checks reference (60 MB) took 2 s, and a model promoted
meanwhile was served only after it while one thread followed both.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from sqlalchemy import Engine
from sqlalchemy.exc import SQLAlchemyError

from app.outage import OutageLog
from flywheel.store.notifications import Listener

logger = logging.getLogger("scanhd.following")

STOP_WAIT_S = 5.0
"""How long :meth:`Follower.stop` waits for a step in progress (a query, a triage)."""


class Follower:
    """Calls ``step`` every ``interval_s`` seconds once started and whenever one of
    ``channels`` is notified; a database error is reported to ``outage`` as ``name``'s, any
    other is logged, and a later call tries again.

    ``stop`` is the event that ends the loop (its own unless given, so that several loops and
    their steps can share one). With ``backoff_max_s``, each failed call doubles the wait before
    the next one, from ``interval_s`` up to that bound; ``prepare_thread`` runs first in the
    thread (a lower CPU priority, say).
    """

    def __init__(
        self,
        name: str,
        step: Callable[[], object],
        interval_s: float,
        engine: Engine,
        outage: OutageLog,
        *channels: str,
        stop: threading.Event | None = None,
        backoff_max_s: float = 0.0,
        prepare_thread: Callable[[], None] | None = None,
    ) -> None:
        self._name = name
        self._step = step
        self._interval_s = interval_s
        self._engine = engine
        self._outage = outage
        self._channels = channels
        self._shares_stop = stop is not None
        self._stop = stop or threading.Event()
        self._backoff_max_s = backoff_max_s
        self._prepare_thread = prepare_thread
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Start following (idempotent); a change committed after this returns is seen."""
        if self._thread is not None:
            return
        if not self._shares_stop:  # a shared one was maybe set meanwhile: that stop stands
            self._stop.clear()
        listener = None
        if self._channels:
            listener = Listener(self._engine, *self._channels, stop=self._stop).listen()
        self._thread = threading.Thread(
            target=self._follow, args=(listener,), name=self._name, daemon=True
        )
        self._thread.start()

    def stop(self, timeout_s: float = STOP_WAIT_S) -> None:
        """End the loop, waiting up to ``timeout_s`` for a step in progress."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)
            self._thread = None

    def _follow(self, listener: Listener | None) -> None:
        if self._prepare_thread is not None:
            self._prepare_thread()
        wait = self._stop.wait if listener is None else listener.wait
        backoff = 0.0
        try:
            while True:
                wait(backoff or self._interval_s)
                if self._stop.is_set():
                    return
                try:
                    self._step()
                except SQLAlchemyError as exc:
                    self._outage.failed(self._name, exc)
                except Exception:  # the thread must outlive one bad call, or nothing follows
                    logger.exception("%s failed", self._name)
                else:
                    self._outage.recovered()
                    backoff = 0.0
                    continue
                backoff = min(2 * backoff or self._interval_s, self._backoff_max_s)
        finally:
            if listener is not None:
                listener.close()
