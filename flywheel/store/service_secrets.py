"""Secrets the service generates once and keeps in the database, so every replica agrees.

Replicas share nothing but the database, so a secret kept in one data dir would make links
signed by one replica fail on another.
"""

from __future__ import annotations

import secrets

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from flywheel.store.models import ServiceSecret

SECRET_BYTES = 32


def shared_secret(session: Session, name: str) -> bytes:
    """The secret called ``name``, generated and stored the first time it is asked for."""
    row = session.get(ServiceSecret, name)
    if row is not None:
        return row.value
    try:
        with session.begin_nested():  # two replicas asking first at once: one insert wins
            session.add(ServiceSecret(name=name, value=secrets.token_bytes(SECRET_BYTES)))
    except IntegrityError:
        pass
    row = session.get(ServiceSecret, name, populate_existing=True)
    assert row is not None
    return row.value
