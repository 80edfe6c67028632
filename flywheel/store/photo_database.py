"""Photo bytes in the database itself, in :class:`~flywheel.store.models.PhotoChunk` rows: the
backend that replicas on one PostgreSQL share (the default there)."""

from __future__ import annotations

from collections.abc import Iterator

from sqlalchemy import delete, func, select
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session

from flywheel.errors import PhotoMissingError, StorageFullError
from flywheel.store.models import Photo, PhotoChunk
from flywheel.store.photos import CHUNK_BYTES, PhotoStore, add_row, dialect_insert

DISK_FULL_SQLSTATE = "53100"
SQLITE_FULL = 13


class DatabasePhotoStore(PhotoStore):
    """Photos as chunks of at most :data:`~flywheel.store.photos.CHUNK_BYTES`, written in the
    caller's transaction (a photo and the record that names it are kept together or not at all)
    and read one chunk per query."""

    def _put(self, session: Session, photo: Photo, data: bytes) -> None:
        add_row(session, photo)  # first: the chunks refer to it
        self.keep(session, photo, data)

    def holds(self, session: Session, photo: Photo) -> bool:
        return _chunk_count(session, photo.sha256) == _chunks_of(photo.size_bytes)

    def keep(self, session: Session, photo: Photo, data: bytes) -> None:
        rows = [
            {"sha256": photo.sha256, "seq": seq, "data": data[start : start + CHUNK_BYTES]}
            for seq, start in enumerate(range(0, len(data), CHUNK_BYTES))
        ]
        # A photo known before, or stored by two requests at once, adds nothing.
        insert = dialect_insert(session, PhotoChunk).on_conflict_do_nothing(
            index_elements=["sha256", "seq"]
        )
        try:
            session.execute(insert, rows)
        except OperationalError as exc:
            if not _is_disk_full(exc):
                raise
            raise StorageFullError(
                "no room for the photo in the database (its disk is full); nothing was "
                "stored, retry once space is freed"
            ) from exc

    def remove(self, session: Session, photo: Photo) -> None:
        session.execute(delete(PhotoChunk).where(PhotoChunk.sha256 == photo.sha256))

    def _chunks(self, session: Session, photo: Photo) -> Iterator[bytes] | None:
        if not self.holds(session, photo):
            return None
        return _read_chunks(session, photo)

    def storage_problem(self, reserve_bytes: int) -> str | None:
        """None: the room the database has is not visible to a client (and a database that
        cannot be reached is /readyz's own check); a photo that does not fit is refused as it
        is stored, with :class:`StorageFullError`, and nothing of its request is kept."""
        return None


def _read_chunks(session: Session, photo: Photo) -> Iterator[bytes]:
    for seq in range(_chunks_of(photo.size_bytes)):
        chunk = session.scalar(
            select(PhotoChunk.data).where(PhotoChunk.sha256 == photo.sha256, PhotoChunk.seq == seq)
        )
        if chunk is None:  # deleted while being read
            raise PhotoMissingError(photo.sha256)
        yield chunk


def _chunk_count(session: Session, sha256: str) -> int:
    count = select(func.count()).select_from(PhotoChunk).where(PhotoChunk.sha256 == sha256)
    return int(session.scalar(count) or 0)


def _chunks_of(size_bytes: int) -> int:
    return max(1, -(-size_bytes // CHUNK_BYTES))


def _is_disk_full(exc: OperationalError) -> bool:
    """PostgreSQL's disk_full, or SQLite's "database or disk is full"."""
    cause = exc.orig
    return (
        getattr(cause, "sqlstate", None) == DISK_FULL_SQLSTATE
        or getattr(cause, "sqlite_errorcode", None) == SQLITE_FULL
    )
