"""Moving every photo's bytes from one photo store to another without losing one.

Each photo is copied in a transaction of its own and read back from the target; only a copy
whose sha256 is the photo's lets its source bytes go. A run that is stopped anywhere (killed,
out of room) leaves every photo in at least one store, and the next run skips what the target
already holds, so running it again finishes the move.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker
from tqdm import tqdm

from flywheel.errors import PhotoChecksumError
from flywheel.store.database import transaction
from flywheel.store.models import Photo
from flywheel.store.photos import PhotoStore


@dataclass
class PhotoMigration:
    photos: int = 0
    copied: int = 0
    already_there: int = 0
    removed: int = 0
    missing: list[str] = field(default_factory=list)
    """Photos in neither store (bytes lost before the migration): nothing to move."""


def migrate_photos(
    sessions: sessionmaker[Session],
    source: PhotoStore,
    target: PhotoStore,
    *,
    keep_source: bool = False,
    progress: bool = True,
) -> PhotoMigration:
    """Copy every photo ``target`` does not hold from ``source``, check it, and (unless
    ``keep_source``) remove it from ``source``."""
    with sessions() as session:
        hashes = session.scalars(select(Photo.sha256).order_by(Photo.sha256)).all()
    summary = PhotoMigration(photos=len(hashes))
    for sha256 in tqdm(hashes, desc="photos", unit="photo", disable=not progress):
        with transaction(sessions) as session:
            photo = session.get(Photo, sha256)
            if photo is None:  # its row went while the migration ran
                continue
            if target.holds(session, photo):
                summary.already_there += 1
            elif source.holds(session, photo):
                data, _ = source.read(session, sha256)
                _check(data, sha256, "source")
                target.keep(session, photo, data)
                summary.copied += 1
            else:
                summary.missing.append(sha256)
                continue
        # Read back what was committed before the source lets its copy go.
        with transaction(sessions) as session:
            data, _ = target.read(session, sha256)
            _check(data, sha256, "target")
            if not keep_source and source.holds(session, photo):
                source.remove(session, photo)
                summary.removed += 1
    return summary


def _check(data: bytes, sha256: str, store: str) -> None:
    actual = hashlib.sha256(data).hexdigest()
    if actual != sha256:
        raise PhotoChecksumError(
            f"photo {sha256} in the {store} store has bytes of sha256 {actual}; nothing of it "
            "was removed"
        )
