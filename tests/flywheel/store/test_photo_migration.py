"""``scanhd photos migrate``: every photo moved between the stores with its sha256 checked, on
both databases; a run killed half-way, run again, finishes; nothing is removed unchecked."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import PhotoChecksumError
from flywheel.store.database import transaction
from flywheel.store.models import Photo, PhotoChunk
from flywheel.store.photo_database import DatabasePhotoStore
from flywheel.store.photo_directory import DirectoryPhotoStore
from flywheel.store.photo_migration import migrate_photos
from flywheel.store.photos import PhotoStore
from tests.photos import encoded

ROOT = Path(__file__).resolve().parents[3]


def fill(
    sessions: sessionmaker[Session], store: PhotoStore, count: int, size: tuple[int, int] = (64, 48)
) -> dict[str, bytes]:
    """``count`` photos put in ``store``; their bytes by sha256."""
    photos = [encoded("PNG", size=size, seed=seed) for seed in range(count)]
    with transaction(sessions) as session:
        return {store.put(session, data): data for data in photos}


def contents(sessions: sessionmaker[Session], store: PhotoStore) -> dict[str, bytes]:
    """The bytes ``store`` holds, by sha256."""
    with sessions() as session:
        rows = session.scalars(select(Photo)).all()
        return {
            row.sha256: store.read(session, row.sha256)[0]
            for row in rows
            if store.holds(session, row)
        }


def test_photos_move_to_the_database_and_back_unchanged(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    directory, database = DirectoryPhotoStore(tmp_path / "photos"), DatabasePhotoStore()
    photos = fill(sessions, directory, 5)

    there = migrate_photos(sessions, directory, database, progress=False)

    assert (there.photos, there.copied, there.removed, there.missing) == (5, 5, 5, [])
    assert contents(sessions, database) == photos
    assert contents(sessions, directory) == {}
    assert not [path for path in (tmp_path / "photos").rglob("*") if path.is_file()]

    back = migrate_photos(sessions, database, directory, keep_source=True, progress=False)

    assert (back.copied, back.removed) == (5, 0)
    assert contents(sessions, directory) == photos
    assert contents(sessions, database) == photos  # kept, as asked
    assert all(hashlib.sha256(data).hexdigest() == sha for sha, data in photos.items())


def test_bytes_that_do_not_match_their_sha256_are_not_moved_and_nothing_is_removed(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    directory, database = DirectoryPhotoStore(tmp_path / "photos"), DatabasePhotoStore()
    photos = fill(sessions, directory, 3)
    damaged = sorted(photos)[1]
    (file,) = (tmp_path / "photos").rglob(f"{damaged}.*")
    file.write_bytes(photos[damaged][:-10])

    with pytest.raises(PhotoChecksumError, match=damaged):
        migrate_photos(sessions, directory, database, progress=False)

    assert set(contents(sessions, database)) == {sorted(photos)[0]}
    assert set(contents(sessions, directory)) == set(photos) - {sorted(photos)[0]}


def migrate_command(to: str) -> list[str]:
    return [sys.executable, "-m", "app.cli.main", "photos", "migrate", "--to", to, "--quiet"]


def service_environment(url: str, data_dir: Path) -> dict[str, str]:
    return {**os.environ, "SCANHD_DATABASE_URL": url, "SCANHD_DATA_DIR": str(data_dir)}


def migrate(url: str, data_dir: Path, to: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        migrate_command(to),
        cwd=ROOT,
        env=service_environment(url, data_dir),
        capture_output=True,
        text=True,
        timeout=300,
    )


def run_killed_half_way(
    url: str, data_dir: Path, to: str, moved: Callable[[], int], total: int
) -> int:
    """Start the command, SIGKILL it once some but not all photos are moved; how many were."""
    process = subprocess.Popen(
        migrate_command(to),
        cwd=ROOT,
        env=service_environment(url, data_dir),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 120
    try:
        while (done := moved()) < total // 4:
            assert process.poll() is None, process.communicate()[1]
            assert time.monotonic() < deadline
            time.sleep(0.005)
        process.send_signal(signal.SIGKILL)
    finally:
        process.wait()
    assert process.returncode == -signal.SIGKILL
    return done


@pytest.mark.parametrize("to", ["database", "directory"])
def test_a_migration_killed_half_way_finishes_when_run_again(
    backend: str, sessions: sessionmaker[Session], tmp_path: Path, to: str
) -> None:
    data_dir = tmp_path / "data"
    directory, database = DirectoryPhotoStore(data_dir / "photos"), DatabasePhotoStore()
    source, target = (directory, database) if to == "database" else (database, directory)
    total = 40
    photos = fill(sessions, source, total, size=(400, 300))  # about 350 KB each

    def moved() -> int:
        if to == "directory":
            return sum(1 for path in (data_dir / "photos").rglob("*.png"))
        with sessions() as session:
            count = select(func.count(func.distinct(PhotoChunk.sha256)))
            return int(session.scalar(count) or 0)

    done = run_killed_half_way(backend, data_dir, to, moved, total)
    assert done < total, "the run ended before it could be killed"

    again = migrate_photos(sessions, source, target, progress=False)

    assert again.copied + again.already_there == total
    assert again.copied <= total - done  # what the killed run had committed is not redone
    assert contents(sessions, target) == photos
    assert contents(sessions, source) == {}


def test_photos_lost_before_the_migration_are_named_and_the_rest_moved(
    backend: str, sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    data_dir = tmp_path / "data"
    directory = DirectoryPhotoStore(data_dir / "photos")
    photos = fill(sessions, directory, 3)
    lost = sorted(photos)[0]
    next((data_dir / "photos").rglob(f"{lost}.*")).unlink()

    run = migrate(backend, data_dir, "database")

    assert run.returncode == 1
    assert "1 photos are in neither store" in run.stderr and lost in run.stderr
    assert contents(sessions, DatabasePhotoStore()) == {
        sha: data for sha, data in photos.items() if sha != lost
    }
