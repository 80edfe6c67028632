"""A photo disk that fills up, for real: a tiny tmpfs mounted as the served data dir's photo
directory, filled first by bytes, then by inodes (which, like a quota, free space does not show)."""

from __future__ import annotations

import errno
import http.client
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import func, select

from flywheel.store.database import make_engine, session_factory
from flywheel.store.models import Photo, RecommendationRecord
from tests.app.service.conftest import Artifact, register, role_keys
from tests.app.service.server_process import ServerProcess, multipart, request, serving

DISK = "size=1m,nr_inodes=32"
RESERVE_BYTES = 256 * 1024
"""The served ``max_image_bytes``: readiness wants room for one photo this large."""


@pytest.fixture
def tiny_photo_disk(tmp_path: Path) -> Iterator[Path]:
    """A 1 MiB tmpfs of 32 inodes mounted at ``tmp_path/data/photos``."""
    photos = tmp_path / "data" / "photos"
    photos.mkdir(parents=True)
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", DISK, "tmpfs", str(photos)], capture_output=True, text=True
    )
    if mounted.returncode != 0:
        pytest.skip(f"a tmpfs cannot be mounted here (it takes root): {mounted.stderr.strip()}")
    try:
        yield photos
    finally:
        subprocess.run(["umount", "--lazy", str(photos)], check=True)


def fill_bytes(disk: Path) -> Path:
    """Write one file until the disk has no byte left; returns it."""
    filler = disk / "filler"
    with filler.open("wb", buffering=0) as handle:
        try:
            while True:
                handle.write(bytes(4096))
        except OSError as exc:
            assert exc.errno == errno.ENOSPC
    return filler


def fill_inodes(disk: Path) -> list[Path]:
    """Create empty files until the disk has no inode left; returns them."""
    empties = []
    for number in range(1000):
        empty = disk / f"empty-{number}"
        try:
            empty.touch()
        except OSError as exc:
            assert exc.errno == errno.ENOSPC
            return empties
        empties.append(empty)
    raise AssertionError("the disk never ran out of inodes")


def count(url: str, model: type) -> int:
    engine = make_engine(url)
    try:
        with session_factory(engine)() as session:
            return int(session.scalar(select(func.count()).select_from(model)) or 0)
    finally:
        engine.dispose()


def photo_files(disk: Path) -> list[str]:
    return sorted(str(path.relative_to(disk)) for path in disk.rglob("*") if path.is_file())


def readiness(connection: http.client.HTTPConnection) -> tuple[int, str | None]:
    status, body, _ = request(connection, "GET", "/readyz")
    assert isinstance(body, dict)
    return status, body["error"]["code"] if status != 200 else None


def test_a_full_photo_disk_is_507_and_unready_until_space_is_back(
    backend: str,
    tmp_path: Path,
    model: Artifact,
    world_photos: list[Path],
    tiny_photo_disk: Path,
) -> None:
    register(backend, model, active=model.version)
    cell_key = role_keys(backend)["cell"]
    first, second = (path.read_bytes() for path in world_photos[:2])
    assert max(len(first), len(second)) < RESERVE_BYTES

    def recommend(connection: http.client.HTTPConnection, photo: bytes) -> tuple[int, object]:
        body, content_type = multipart({"instruction": "check the solder joints"}, photo)
        headers = {"Content-Type": content_type, "X-API-Key": cell_key}
        status, answer, _ = request(connection, "POST", "/v1/recommend", body, headers)
        return status, answer

    server: ServerProcess
    with serving(
        backend,
        tmp_path / "data",
        tmp_path / "server.log",
        max_image_bytes=RESERVE_BYTES,
        photo_store="directory",  # the disk that fills is the photo directory's
    ) as server:
        connection = server.connection()
        assert readiness(connection) == (200, None)

        # Out of bytes: free space shows it before any photo fails.
        filler = fill_bytes(tiny_photo_disk)
        assert readiness(connection) == (503, "insufficient_storage")
        kept_socket = connection.sock
        status, answer = recommend(connection, first)
        assert status == 507, answer
        assert isinstance(answer, dict) and answer["error"]["code"] == "insufficient_storage"
        # The same connection answers the next request: the 507 did not close it.
        assert readiness(connection) == (503, "insufficient_storage")
        assert connection.sock is kept_socket
        assert photo_files(tiny_photo_disk) == ["filler"]
        assert count(backend, RecommendationRecord) == count(backend, Photo) == 0

        filler.unlink()
        assert readiness(connection) == (200, None)
        assert recommend(connection, first)[0] == 200
        assert count(backend, RecommendationRecord) == count(backend, Photo) == 1

        # Out of inodes: free space looks fine, so readiness learns it from the failed write
        # and tries a file of that size again until one fits.
        empties = fill_inodes(tiny_photo_disk)
        assert readiness(connection) == (200, None)
        status, answer = recommend(connection, second)
        assert status == 507, answer
        assert readiness(connection) == (503, "insufficient_storage")
        assert readiness(connection) == (503, "insufficient_storage")
        assert connection.sock is kept_socket
        assert count(backend, RecommendationRecord) == count(backend, Photo) == 1
        for empty in empties:
            empty.unlink()
        assert readiness(connection) == (200, None)
        assert recommend(connection, second)[0] == 200
        assert count(backend, RecommendationRecord) == count(backend, Photo) == 2
        assert not [name for name in photo_files(tiny_photo_disk) if "/." in f"/{name}"]
        connection.close()

    errors = [line for line in server.log_lines() if line.get("level") == "error"]
    assert errors == []
