"""Stored consistency references: ``scanhd worker`` adds one whenever the canonical samples
changed, every web worker reads the newest. Only the newest few are kept (a reference holds the
embeddings of every canonical sample, tens of MB on a plant's store)."""

from __future__ import annotations

import hashlib

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from flywheel.store.models import CheckReference, SampleEvent

KEEP = 2
"""References kept: the newest, and the one a web worker may be reading while it is added."""


def last_status_event(session: Session) -> int:
    """The id of the newest change of any sample's status (0 before the first)."""
    newest = session.scalar(select(func.max(SampleEvent.id)).where(SampleEvent.action == "status"))
    return int(newest or 0)


def newest(session: Session) -> CheckReference | None:
    """The newest stored reference, without its bytes."""
    return session.scalars(
        select(CheckReference).order_by(CheckReference.id.desc()).limit(1)
    ).first()


def read(session: Session, reference_id: int) -> bytes | None:
    """The bytes of a reference, None when it was removed meanwhile or they are damaged."""
    row = session.get(CheckReference, reference_id)
    if row is None or hashlib.sha256(row.data).hexdigest() != row.sha256:
        return None
    return row.data


def add(session: Session, data: bytes, samples: int, through_event: int) -> CheckReference:
    """Store a new reference and remove all but the newest :data:`KEEP`."""
    row = CheckReference(
        samples=samples,
        through_event=through_event,
        sha256=hashlib.sha256(data).hexdigest(),
        data=data,
    )
    session.add(row)
    session.flush()
    kept = select(CheckReference.id).order_by(CheckReference.id.desc()).limit(KEEP)
    session.execute(delete(CheckReference).where(CheckReference.id.not_in(kept.scalar_subquery())))
    return row
