"""A web worker's view of what other processes write: a thread per thing it follows.

Each :class:`Follower` calls its ``sync`` in a daemon thread of its own, every poll interval
and, on PostgreSQL, as soon as one of its channels is notified. Things are followed in separate
threads so that a slow one never holds up another: loading a new checks reference (60 MB)
took 2 s, and a model promoted meanwhile was served only after it.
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


class Follower:
    """Calls ``sync`` every ``interval_s`` seconds (:meth:`start`) and whenever one of
    ``channels`` is notified; a database error is reported to ``outage`` as ``name``'s, any
    other is logged, and the next call tries again."""

    def __init__(
        self,
        name: str,
        sync: Callable[[], None],
        engine: Engine,
        outage: OutageLog,
        *channels: str,
    ) -> None:
        self._name = name
        self._sync = sync
        self._engine = engine
        self._outage = outage
        self._channels = channels
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self, interval_s: float) -> None:
        """Start following (idempotent); a change committed after this returns is seen."""
        if self._thread is not None:
            return
        self._stop.clear()
        listener = None
        if self._channels:
            listener = Listener(self._engine, *self._channels, stop=self._stop).listen()
        self._thread = threading.Thread(
            target=self._follow, args=(listener, interval_s), name=self._name, daemon=True
        )
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None

    def _follow(self, listener: Listener | None, interval_s: float) -> None:
        wait = self._stop.wait if listener is None else listener.wait
        try:
            while not self._stop.is_set():
                wait(interval_s)
                if self._stop.is_set():
                    return
                try:
                    self._sync()
                except SQLAlchemyError as exc:
                    self._outage.failed(self._name, exc)
                except Exception:  # the thread must outlive one bad call, or nothing follows
                    logger.exception("%s failed", self._name)
                else:
                    self._outage.recovered()
        finally:
            if listener is not None:
                listener.close()
