"""Named leases in the database: one holder at a time across every replica.

Taking a lease is one conditional UPDATE (or the INSERT that creates the row), so it is atomic
on SQLite and PostgreSQL alike. A holder keeps a short lease alive with a :class:`Heartbeat`; a
holder that dies stops renewing it, and the next taker takes it over once it expired.
"""

from __future__ import annotations

import logging
import threading
from datetime import timedelta

from sqlalchemy import or_, select, update
from sqlalchemy.exc import IntegrityError, SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from flywheel.store.models import Lease, utc_now

logger = logging.getLogger("scanhd.leases")


def acquire(sessions: sessionmaker[Session], name: str, holder: str, ttl: timedelta) -> bool:
    """Take lease ``name`` for ``ttl``; False when someone else holds an unexpired one."""
    now = utc_now()
    with sessions() as session, session.begin():
        result = session.execute(
            update(Lease)
            .where(
                Lease.name == name,
                or_(Lease.holder.is_(None), Lease.expires_at < now, Lease.holder == holder),
            )
            .values(holder=holder, expires_at=now + ttl)
        )
        if result.rowcount == 1:  # type: ignore[attr-defined]
            return True
        exists = session.get(Lease, name) is not None
    if exists:
        return False
    try:
        with sessions() as session, session.begin():
            session.add(Lease(name=name, holder=holder, expires_at=now + ttl))
    except IntegrityError:
        return False  # another replica created it first
    return True


def renew(sessions: sessionmaker[Session], name: str, holder: str, ttl: timedelta) -> bool:
    """Move the expiry of ``holder``'s lease ``ttl`` ahead; False when another holder took it."""
    with sessions() as session, session.begin():
        result = session.execute(
            update(Lease)
            .where(Lease.name == name, Lease.holder == holder)
            .values(expires_at=utc_now() + ttl)
        )
        return bool(result.rowcount == 1)  # type: ignore[attr-defined]


def holds(session: Session, name: str, holder: str) -> bool:
    """Whether ``holder`` still holds lease ``name``, locking its row until the transaction ends
    (on PostgreSQL; SQLite's writer lock serialises the takeover already)."""
    found = session.scalar(select(Lease.holder).where(Lease.name == name).with_for_update())
    return found == holder


class Heartbeat:
    """Renews a held lease every ``every`` for ``ttl`` in a daemon thread until :meth:`stop`.

    The lease then expires ``ttl`` after its holder's last sign of life rather than after a
    fixed run time. A renewal the database refuses is retried at the next beat (logged once);
    a lease another holder took over ends the heartbeat and sets :attr:`lost`.
    """

    def __init__(
        self,
        sessions: sessionmaker[Session],
        name: str,
        holder: str,
        ttl: timedelta,
        every: timedelta,
    ) -> None:
        self._sessions = sessions
        self._name, self._holder = name, holder
        self._ttl, self._every = ttl, every
        self._stopped = threading.Event()
        self._thread = threading.Thread(target=self._beat, name=f"lease-{name}", daemon=True)
        self.lost = False

    def start(self) -> Heartbeat:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stopped.set()
        if self._thread.is_alive():
            self._thread.join()

    def _beat(self) -> None:
        failing = False
        while not self._stopped.wait(self._every.total_seconds()):
            try:
                renewed = renew(self._sessions, self._name, self._holder, self._ttl)
            except SQLAlchemyError as exc:
                if not failing:
                    logger.warning(
                        "lease %s: renewal failed, retrying: %s", self._name, type(exc).__name__
                    )
                failing = True
                continue
            if failing:
                logger.info("lease %s: renewed again", self._name)
                failing = False
            if not renewed:
                self.lost = True
                logger.warning("lease %s was taken over from %s", self._name, self._holder)
                return


def release(sessions: sessionmaker[Session], name: str, holder: str) -> None:
    with sessions() as session, session.begin():
        release_in(session, name, holder)


def release_in(session: Session, name: str, holder: str) -> None:
    """Release ``holder``'s lease inside the caller's transaction (with what it changes)."""
    session.execute(
        update(Lease)
        .where(Lease.name == name, Lease.holder == holder)
        .values(holder=None, expires_at=None)
    )


def held(sessions: sessionmaker[Session], name: str) -> str | None:
    """The current holder of an unexpired lease, if any."""
    with sessions() as session:
        lease = session.get(Lease, name)
        if lease is None or lease.holder is None or lease.expires_at is None:
            return None
        return lease.holder if lease.expires_at >= utc_now() else None
