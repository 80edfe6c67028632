"""Photos kept by content: ``<root>/<aa>/<sha256>.<ext>``, one file per distinct photo."""

from __future__ import annotations

import errno
import hashlib
import os
import tempfile
from pathlib import Path

from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from flywheel.errors import NotFoundError, StorageFullError
from flywheel.store.models import Photo, utc_now
from scanhd.images import image_header

MEDIA_TYPES = {"JPEG": "image/jpeg", "PNG": "image/png", "BMP": "image/bmp", "TIFF": "image/tiff"}
EXTENSIONS = {"image/jpeg": "jpg", "image/png": "png", "image/bmp": "bmp", "image/tiff": "tiff"}
NO_ROOM = (errno.ENOSPC, errno.EDQUOT)


class PhotoStore:
    """Content-addressed photo files under ``root`` with one ``photos`` row each."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self._unfitting_bytes: int | None = None
        """Size of the last photo that found no room, until one of that size fits again."""

    def path_of(self, sha256: str, media_type: str) -> Path:
        return self.root / sha256[:2] / f"{sha256}.{EXTENSIONS[media_type]}"

    def put(self, session: Session, data: bytes) -> str:
        """Store the bytes of a photo :func:`~scanhd.images.decode_image` accepted (once per
        content), add its row with the format and size its header gives; returns the sha256."""
        sha256 = hashlib.sha256(data).hexdigest()
        header = image_header(data)
        media_type = MEDIA_TYPES[header.format]
        path = self.path_of(sha256, media_type)
        if not path.exists():
            self._write(path, data)
        row = {
            "sha256": sha256,
            "media_type": media_type,
            "size_bytes": len(data),
            "width": header.width,
            "height": header.height,
            "created_at": utc_now(),
        }
        # One statement whether or not the photo is known (a cell's photos almost never are):
        # a photo stored before, or arriving from two cells at once, makes the insert a no-op
        # instead of a key violation that would fail its request.
        insert = (
            postgresql.insert if session.get_bind().dialect.name == "postgresql" else sqlite.insert
        )
        session.execute(
            insert(Photo).values(**row).on_conflict_do_nothing(index_elements=["sha256"])
        )
        return sha256

    def _write(self, path: Path, data: bytes) -> None:
        try:
            _write_atomically(path, data)
        except OSError as exc:
            if exc.errno not in NO_ROOM:
                raise
            self._unfitting_bytes = len(data)
            raise StorageFullError(
                f"no room for the photo on the photo disk ({os.strerror(exc.errno)}); "
                "nothing was stored, retry once space is freed"
            ) from exc
        self._unfitting_bytes = None

    def storage_problem(self, reserve_bytes: int) -> str | None:
        """Why a photo may not be stored now, or None when one would fit.

        Free space under ``reserve_bytes`` (room for the largest accepted photo) is read from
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

    def read(self, session: Session, sha256: str) -> tuple[bytes, str]:
        """A stored photo's bytes and media type."""
        photo = session.get(Photo, sha256)
        if photo is None:
            raise NotFoundError("photo", sha256)
        return self.path_of(sha256, photo.media_type).read_bytes(), photo.media_type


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


def _write_atomically(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=".incoming-")
    try:
        with os.fdopen(descriptor, "wb") as handle:
            handle.write(data)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
