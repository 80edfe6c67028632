"""Photo bytes as files under one directory: ``<root>/<aa>/<sha256>.<ext>``, the single-machine
backend (the default with SQLite)."""

from __future__ import annotations

import errno
import os
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from sqlalchemy.orm import Session

from flywheel.errors import StorageFullError
from flywheel.store.models import Photo
from flywheel.store.photos import CHUNK_BYTES, EXTENSIONS, PhotoStore, _write_atomically, add_row

NO_ROOM = (errno.ENOSPC, errno.EDQUOT)


class DirectoryPhotoStore(PhotoStore):
    """Content-addressed photo files under ``root``."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self._unfitting_bytes: int | None = None
        """Size of the last photo that found no room, until one of that size fits again."""

    def _path_of(self, photo: Photo) -> Path:
        return self.root / photo.sha256[:2] / f"{photo.sha256}.{EXTENSIONS[photo.media_type]}"

    def _put(self, session: Session, photo: Photo, data: bytes) -> None:
        # The file first: a crash between the two leaves a file without a row, never the reverse.
        if not self.holds(session, photo):
            self.keep(session, photo, data)
        add_row(session, photo)

    def holds(self, session: Session, photo: Photo) -> bool:
        return self._path_of(photo).is_file()

    def keep(self, session: Session, photo: Photo, data: bytes) -> None:
        try:
            _write_atomically(self._path_of(photo), data)
        except OSError as exc:
            if exc.errno not in NO_ROOM:
                raise
            self._unfitting_bytes = len(data)
            raise StorageFullError(
                f"no room for the photo on the photo disk ({os.strerror(exc.errno)}); "
                "nothing was stored, retry once space is freed"
            ) from exc
        self._unfitting_bytes = None

    def remove(self, session: Session, photo: Photo) -> None:
        self._path_of(photo).unlink(missing_ok=True)

    def _chunks(self, session: Session, photo: Photo) -> Iterator[bytes] | None:
        try:
            handle = self._path_of(photo).open("rb")
        except FileNotFoundError:
            return None
        return _read_chunks(handle)

    def storage_problem(self, reserve_bytes: int) -> str | None:
        """Free space under ``reserve_bytes`` (room for the largest accepted photo) is read from
        the file system, so every worker sees it, and it clears itself once space is back. A
        quota or a lack of inodes does not show there: a photo that found no room is therefore
        remembered, and a file of its size is tried again here until it fits.
        """
        free = _free_bytes(self.root)
        if free < reserve_bytes:
            return (
                f"the photo disk has {free} bytes free, less than the largest accepted photo "
                f"({reserve_bytes} bytes)"
            )
        unfitting = self._unfitting_bytes
        if unfitting is not None:
            failure = _no_room_for(self.root, unfitting)
            if failure is not None:
                return f"a photo of {unfitting} bytes does not fit on the photo disk ({failure})"
            self._unfitting_bytes = None
        return None


def _read_chunks(handle: BinaryIO) -> Iterator[bytes]:
    with handle:
        while chunk := handle.read(CHUNK_BYTES):
            yield chunk


def _free_bytes(root: Path) -> int:
    """Bytes an unprivileged writer may still use on the file system holding ``root``."""
    existing = next(path for path in (root, *root.parents) if path.exists())
    status = os.statvfs(existing)
    return status.f_bavail * status.f_frsize


def _no_room_for(root: Path, size: int) -> str | None:
    """Why a file of ``size`` bytes cannot be written under ``root`` (None: it can)."""
    probe = root / ".room-probe"
    try:
        _write_atomically(probe, bytes(size))
        probe.unlink(missing_ok=True)
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    return None
