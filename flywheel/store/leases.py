"""Named leases in the database: one holder at a time across every replica.

Taking a lease is one conditional UPDATE (or the INSERT that creates the row), so it is atomic
on SQLite and PostgreSQL alike; a holder that dies loses the lease when it expires.
"""

from __future__ import annotations

from datetime import timedelta

from sqlalchemy import or_, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from flywheel.store.models import Lease, utc_now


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


def release(sessions: sessionmaker[Session], name: str, holder: str) -> None:
    with sessions() as session, session.begin():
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
