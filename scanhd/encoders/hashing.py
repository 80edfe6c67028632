"""Content hashes of model files, computed once per process and file version."""

from __future__ import annotations

import hashlib
from functools import cache
from pathlib import Path


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes.

    Memoised on the resolved path, size and modification time, so a fingerprint asked for
    many times hashes a large checkpoint once, and a replaced file is hashed again.
    """
    resolved = Path(path).resolve()
    stat = resolved.stat()
    return _hash_file(resolved, stat.st_size, stat.st_mtime_ns)


@cache
def _hash_file(path: Path, size: int, mtime_ns: int) -> str:
    # size and mtime_ns only key the memo.
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        while chunk := handle.read(1 << 20):
            digest.update(chunk)
    return digest.hexdigest()
