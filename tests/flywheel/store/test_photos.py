import hashlib
from pathlib import Path

import pytest
from sqlalchemy import event, func, select
from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import NotFoundError
from flywheel.store.database import transaction
from flywheel.store.models import Photo
from flywheel.store.photo_directory import DirectoryPhotoStore
from tests.photos import encoded


@pytest.mark.parametrize(("fmt", "extension"), [("JPEG", "jpg"), ("PNG", "png"), ("TIFF", "tiff")])
def test_a_photo_is_stored_under_the_sha256_of_its_bytes(
    sessions: sessionmaker[Session], tmp_path: Path, fmt: str, extension: str
) -> None:
    store = DirectoryPhotoStore(tmp_path / "photos")
    data = encoded(fmt, size=(40, 30))
    with transaction(sessions) as session:
        sha256 = store.put(session, data)
    assert sha256 == hashlib.sha256(data).hexdigest()
    path = tmp_path / "photos" / sha256[:2] / f"{sha256}.{extension}"
    assert path.read_bytes() == data
    with sessions() as session:
        row = session.get(Photo, sha256)
        assert row is not None
        assert (row.width, row.height, row.size_bytes) == (40, 30, len(data))
        assert store.read(session, sha256) == (data, row.media_type)


def test_the_same_photo_is_kept_once(sessions: sessionmaker[Session], tmp_path: Path) -> None:
    store = DirectoryPhotoStore(tmp_path / "photos")
    data = encoded("PNG")
    for _ in range(2):
        with transaction(sessions) as session:
            store.put(session, data)
    with sessions() as session:
        assert session.scalar(select(func.count()).select_from(Photo)) == 1
    files = [path for path in (tmp_path / "photos").rglob("*") if path.is_file()]
    assert len(files) == 1


def test_storing_a_photo_takes_one_statement_new_or_known(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    """Every answer stores its photo inside the request's transaction: a lookup before the
    insert was a second round trip for a photo that is almost always new."""
    store = DirectoryPhotoStore(tmp_path / "photos")
    data = encoded("PNG")
    statements: list[str] = []

    def record(_connection: object, _cursor: object, statement: str, *_: object) -> None:
        statements.append(statement)

    with transaction(sessions) as session:
        engine = session.get_bind()
        event.listen(engine, "before_cursor_execute", record)
        try:
            store.put(session, data)
            store.put(session, data)
        finally:
            event.remove(engine, "before_cursor_execute", record)
    assert [statement.split()[0] for statement in statements] == ["INSERT", "INSERT"]
    with sessions() as session:
        assert session.scalar(select(func.count()).select_from(Photo)) == 1


def test_reading_an_unknown_photo_is_not_found(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    with sessions() as session, pytest.raises(NotFoundError):
        DirectoryPhotoStore(tmp_path).read(session, "0" * 64)
