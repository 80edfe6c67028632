"""Photos kept by content: ``<root>/<aa>/<sha256>.<ext>``, one file per distinct photo."""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

from PIL import Image
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from flywheel.errors import NotFoundError
from flywheel.store.models import Photo, utc_now

MEDIA_TYPES = {"JPEG": "image/jpeg", "PNG": "image/png", "BMP": "image/bmp", "TIFF": "image/tiff"}
EXTENSIONS = {"image/jpeg": "jpg", "image/png": "png", "image/bmp": "bmp", "image/tiff": "tiff"}


class PhotoStore:
    """Content-addressed photo files under ``root`` with one ``photos`` row each."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    def path_of(self, sha256: str, media_type: str) -> Path:
        return self.root / sha256[:2] / f"{sha256}.{EXTENSIONS[media_type]}"

    def put(self, session: Session, data: bytes, image: Image.Image, format_name: str) -> str:
        """Store a decoded photo's bytes (once per content), add its row; returns the sha256."""
        sha256 = hashlib.sha256(data).hexdigest()
        media_type = MEDIA_TYPES[format_name]
        path = self.path_of(sha256, media_type)
        if not path.exists():
            _write_atomically(path, data)
        if session.get(Photo, sha256) is None:
            width, height = image.size
            row = {
                "sha256": sha256,
                "media_type": media_type,
                "size_bytes": len(data),
                "width": width,
                "height": height,
                "created_at": utc_now(),
            }
            # The same photo may arrive from two cells at once: the second insert is a no-op
            # instead of a key violation that would fail its request.
            insert = (
                postgresql.insert
                if session.get_bind().dialect.name == "postgresql"
                else sqlite.insert
            )
            session.execute(
                insert(Photo).values(**row).on_conflict_do_nothing(index_elements=["sha256"])
            )
        return sha256

    def read(self, session: Session, sha256: str) -> tuple[bytes, str]:
        """A stored photo's bytes and media type."""
        photo = session.get(Photo, sha256)
        if photo is None:
            raise NotFoundError("photo", sha256)
        return self.path_of(sha256, photo.media_type).read_bytes(), photo.media_type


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
