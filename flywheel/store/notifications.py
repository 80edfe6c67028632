"""Wake-ups between processes sharing one PostgreSQL: LISTEN/NOTIFY beside the polls.

A write that others poll for (a model activated, a sample becoming canonical or rejected, a
retrain queued) sends a notification on its channel with :func:`notify`; PostgreSQL delivers it
when the transaction commits, and not at all if it rolls back. A process waiting in
:meth:`Listener.wait` then looks at once instead of at its next poll. The poll stays as the
fallback: a notification missed while the listening connection is down costs one poll interval,
and SQLite, which has no notifications, keeps polling alone.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

from sqlalchemy import Engine, func, select
from sqlalchemy.orm import Session

logger = logging.getLogger("scanhd.notifications")

MODEL_CHANNEL = "scanhd_model"
"""The active model version changed (the web workers' model followers listen)."""
RETRAIN_CHANNEL = "scanhd_retrain"
"""A retrain was queued or a sample became canonical or rejected (``scanhd worker`` listens)."""
STOP_CHECK_S = 0.5
"""Longest a wait goes without looking whether its loop was told to stop."""


def notify(session: Session, channel: str) -> None:
    """Wake the listeners of ``channel`` once ``session``'s transaction commits (PostgreSQL;
    nothing on SQLite)."""
    if session.get_bind().dialect.name == "postgresql":
        session.execute(select(func.pg_notify(channel, "")))


class Listener:
    """Waits for a notification on ``channels``, or until a poll interval has passed.

    It holds a connection of its own (outside the engine's pool) for the life of its loop and
    is used by one thread at a time; a connection that fails is dropped and opened again at the
    next wait, and until then :meth:`wait` just sleeps.
    """

    def __init__(self, engine: Engine, *channels: str, stop: threading.Event) -> None:
        self._engine = engine
        self._channels = channels
        self._stop = stop
        self._listening = engine.dialect.name == "postgresql"
        self._connection: Any = None

    def listen(self) -> Listener:
        """Start listening now (else at the first wait), so that nothing committed after this
        returns is missed."""
        if self._listening:
            self._connect()
        return self

    def wait(self, timeout_s: float) -> bool:
        """Return after ``timeout_s`` or as soon as a notification (True) or a stop arrives."""
        deadline = time.monotonic() + timeout_s
        connection = self._connect() if self._listening else None
        if connection is None:
            self._stop.wait(timeout_s)
            return False
        try:
            while not self._stop.is_set():
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                timeout = min(remaining, STOP_CHECK_S)
                if list(connection.notifies(timeout=timeout, stop_after=1)):
                    list(connection.notifies(timeout=0))  # those behind it: one look covers all
                    return True
        except Exception as exc:  # a dropped connection: the poll carries on until it is back
            # Info, not a warning: the loop's own queries report an outage (OutageLog).
            logger.info("listening on %s stopped, polling: %s", ", ".join(self._channels), exc)
            self.close()
            self._stop.wait(max(0.0, deadline - time.monotonic()))
        return False

    def close(self) -> None:
        connection, self._connection = self._connection, None
        if connection is not None:
            try:
                connection.close()
            except Exception:  # closing a broken connection has nothing left to do
                logger.debug("closing a listening connection failed")

    def _connect(self) -> Any:
        """The listening driver connection, opened now if there is none; None while the
        database cannot be reached."""
        if self._connection is not None:
            return self._connection
        try:
            pooled = self._engine.raw_connection()
        except Exception as exc:
            logger.debug("cannot listen on %s: %s", ", ".join(self._channels), exc)
            return None
        connection: Any = pooled.driver_connection  # the driver's own (psycopg) connection
        pooled.detach()  # held for the loop's life, so not one of the pool's connections
        try:
            connection.rollback()
            connection.autocommit = True
            for channel in self._channels:
                connection.execute(f"LISTEN {channel}")
        except Exception as exc:
            logger.debug("cannot listen on %s: %s", ", ".join(self._channels), exc)
            pooled.close()
            return None
        self._connection = connection
        return connection
