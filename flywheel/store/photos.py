"""Photos kept by content, one per distinct photo: a ``photos`` row (format, size) for each, and
its bytes in a backend (:mod:`flywheel.store.photo_directory`, :mod:`flywheel.store.photo_database`)
that only the store knows."""

from __future__ import annotations

import hashlib
import os
import tempfile
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from flywheel.errors import NotFoundError, PhotoMissingError
from flywheel.store.models import Photo, utc_now
from scanhd.images import image_header

MEDIA_TYPES = {"JPEG": "image/jpeg", "PNG": "image/png", "BMP": "image/bmp", "TIFF": "image/tiff"}
EXTENSIONS = {"image/jpeg": "jpg", "image/png": "png", "image/bmp": "bmp", "image/tiff": "tiff"}
CHUNK_BYTES = 512 * 1024
"""How much of a photo is read (and, in the database, kept in one row) at a time."""


@dataclass(frozen=True)
class StoredPhoto:
    """A photo opened for reading: its bytes come piece by piece from ``chunks``."""

    media_type: str
    size_bytes: int
    chunks: Iterator[bytes]


class PhotoStore(ABC):
    """Photos by the sha256 of their bytes, each with one ``photos`` row; where the bytes live
    is the backend's business, and nothing outside the store depends on it."""

    def put(self, session: Session, data: bytes) -> str:
        """Store the bytes of a photo :func:`~scanhd.images.decode_image` accepted (once per
        content), add its row with the format and size its header gives; returns the sha256."""
        header = image_header(data)
        photo = Photo(
            sha256=hashlib.sha256(data).hexdigest(),
            media_type=MEDIA_TYPES[header.format],
            size_bytes=len(data),
            width=header.width,
            height=header.height,
            created_at=utc_now(),
        )
        self._put(session, photo, data)
        return photo.sha256

    def read(
        self, session: Session, sha256: str, *, sample_id: str | None = None
    ) -> tuple[bytes, str]:
        """A stored photo's bytes (of this one photo only) and media type."""
        photo = self.open(session, sha256, sample_id=sample_id)
        return b"".join(photo.chunks), photo.media_type

    def open(self, session: Session, sha256: str, *, sample_id: str | None = None) -> StoredPhoto:
        """A stored photo, to read piece by piece; :class:`PhotoMissingError` (naming
        ``sample_id`` when given) at once if its bytes are gone."""
        photo = session.get(Photo, sha256)
        if photo is None:
            raise NotFoundError("photo", sha256)
        chunks = self._chunks(session, photo)
        if chunks is None:
            raise PhotoMissingError(sha256, sample_id)
        return StoredPhoto(photo.media_type, photo.size_bytes, chunks)

    @abstractmethod
    def holds(self, session: Session, photo: Photo) -> bool:
        """Whether the bytes of ``photo`` are in this store."""

    @abstractmethod
    def keep(self, session: Session, photo: Photo, data: bytes) -> None:
        """Keep the bytes of ``photo``, whose row exists (a migration copying them in)."""

    @abstractmethod
    def remove(self, session: Session, photo: Photo) -> None:
        """Drop the bytes of ``photo`` (a migration done with its source); the row stays."""

    @abstractmethod
    def storage_problem(self, reserve_bytes: int) -> str | None:
        """Why a photo of up to ``reserve_bytes`` may not be stored now, or None."""

    @abstractmethod
    def _chunks(self, session: Session, photo: Photo) -> Iterator[bytes] | None:
        """The bytes of ``photo`` piece by piece, or None when they are not here."""

    @abstractmethod
    def _put(self, session: Session, photo: Photo, data: bytes) -> None:
        """Keep ``data``, the bytes of ``photo``, and add its row with :func:`add_row`."""


def add_row(session: Session, photo: Photo) -> None:
    """Add the row of ``photo``, unless it is known."""
    # One statement whether or not the photo is known (a cell's photos almost never are):
    # a photo stored before, or arriving from two cells at once, makes the insert a no-op
    # instead of a key violation that would fail its request.
    row = {column.key: getattr(photo, column.key) for column in Photo.__table__.columns}
    session.execute(
        dialect_insert(session, Photo)
        .values(**row)
        .on_conflict_do_nothing(index_elements=["sha256"])
    )


def dialect_insert(session: Session, table: Any) -> Any:
    """An INSERT of the session's database that can take ``on_conflict_do_nothing``."""
    insert = postgresql.insert if session.get_bind().dialect.name == "postgresql" else sqlite.insert
    return insert(table)


def _write_atomically(path: Path, data: bytes) -> None:
    """Write ``path`` whole or not at all (a temporary file renamed over it)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=".incoming-")
    try:
        with os.fdopen(descriptor, "wb") as handle:
            handle.write(data)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
