"""Both photo stores behind the one interface, on both databases: what goes in comes out, piece
by piece; bytes deleted by hand are a PhotoMissingError naming the sample; the database store
keeps a photo in the transaction of the record that names it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import delete, func, select, text
from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import PhotoMissingError, StorageFullError
from flywheel.store import samples
from flywheel.store.database import make_engine, session_factory, sqlite_url, transaction, upgrade
from flywheel.store.embeddings import image_embeddings
from flywheel.store.models import Photo, PhotoChunk, Sample
from flywheel.store.photo_database import DatabasePhotoStore
from flywheel.store.photo_directory import DirectoryPhotoStore
from flywheel.store.photos import CHUNK_BYTES, PhotoStore
from scanhd.encoders import build_encoder
from scanhd.images import decode_image
from tests.flywheel.store.conftest import ADVICE
from tests.photos import encoded

LARGE = (800, 600)
"""Random pixels as PNG: about 1.4 MB, three chunks."""


@pytest.fixture(params=["directory", "database"])
def store(request: pytest.FixtureRequest, tmp_path: Path) -> PhotoStore:
    if request.param == "database":
        return DatabasePhotoStore()
    return DirectoryPhotoStore(tmp_path / "photos")


def remove_by_hand(store: PhotoStore, session: Session, sha256: str) -> None:
    """What an operator's ``rm`` or ``DELETE`` does, around the store."""
    if isinstance(store, DirectoryPhotoStore):
        (file,) = store.root.rglob(f"{sha256}.*")
        file.unlink()
    else:
        session.execute(delete(PhotoChunk).where(PhotoChunk.sha256 == sha256))


def add_sample(session: Session, sha256: str) -> Sample:
    entry = samples.SampleInput(
        instruction="check the rim",
        photo_sha256=sha256,
        parameters=dict(ADVICE),
        provenance="import",
    )
    return samples.add_sample(session, entry, actor="test", reason="a test sample")


def test_a_large_photo_comes_back_whole_in_pieces(
    sessions: sessionmaker[Session], store: PhotoStore
) -> None:
    data = encoded("PNG", size=LARGE)
    assert len(data) > 2 * CHUNK_BYTES
    with transaction(sessions) as session:
        sha256 = store.put(session, data)
        assert store.put(session, data) == sha256  # known content: nothing added
    with sessions() as session:
        photo = store.open(session, sha256)
        chunks = list(photo.chunks)
        assert (photo.media_type, photo.size_bytes) == ("image/png", len(data))
        assert [len(chunk) for chunk in chunks[:-1]] == [CHUNK_BYTES] * (len(chunks) - 1)
        assert b"".join(chunks) == data
        assert store.read(session, sha256) == (data, "image/png")
        assert session.scalar(select(func.count()).select_from(Photo)) == 1
        row = session.get(Photo, sha256)
        assert row is not None and store.holds(session, row)


def test_bytes_deleted_by_hand_are_a_missing_photo_naming_the_sample(
    sessions: sessionmaker[Session], store: PhotoStore
) -> None:
    with transaction(sessions) as session:
        sha256 = store.put(session, encoded("JPEG", seed=3))
        sample = add_sample(session, sha256)
        remove_by_hand(store, session, sha256)
    with sessions() as session:
        with pytest.raises(PhotoMissingError) as raised:
            store.open(session, sha256, sample_id=sample.id)
        assert sample.id in str(raised.value) and sha256 in str(raised.value)
        assert raised.value.field == "sample_id"
        row = session.get(Photo, sha256)
        assert row is not None and not store.holds(session, row)


def test_embeddings_of_samples_are_read_from_the_store(
    sessions: sessionmaker[Session], store: PhotoStore
) -> None:
    """What a retrain and the checks do with samples that have no embedding yet."""
    encoder = build_encoder("lite")
    photos = [encoded("JPEG", size=(96, 72), seed=seed) for seed in (5, 6)]
    with transaction(sessions) as session:
        rows = [add_sample(session, store.put(session, data)) for data in photos]
    with transaction(sessions) as session:
        rows = [row for row in (session.get(Sample, row.id) for row in rows) if row is not None]
        computed = image_embeddings(session, rows, encoder, store)
    expected = encoder.encode_images(
        [decode_image(data, min_size=encoder.decode_size) for data in photos]
    )
    np.testing.assert_allclose(computed, expected, rtol=1e-5, atol=1e-6)
    with sessions() as session:
        kept = session.scalars(select(Sample).order_by(Sample.id)).all()
        assert all(row.image_embedding is not None for row in kept)


def test_the_database_store_keeps_a_photo_with_its_transaction_or_not_at_all(
    sessions: sessionmaker[Session],
) -> None:
    store = DatabasePhotoStore()
    data = encoded("PNG", size=LARGE, seed=1)
    with pytest.raises(RuntimeError), transaction(sessions) as session:
        store.put(session, data)
        raise RuntimeError("the request failed after storing its photo")
    with sessions() as session:
        assert session.scalar(select(func.count()).select_from(Photo)) == 0
        assert session.scalar(select(func.count()).select_from(PhotoChunk)) == 0


def test_a_full_sqlite_database_refuses_a_photo_as_storage_full(tmp_path: Path) -> None:
    """(PostgreSQL's disk_full, 53100, takes a full disk under the server.)"""
    url = sqlite_url(tmp_path / "full.db")
    upgrade(url)
    engine = make_engine(url)
    sessions = session_factory(engine)
    try:
        with transaction(sessions) as session:
            pages = session.scalar(text("PRAGMA page_count"))
            # The file may grow by a few pages only: far less than the photo.
            session.execute(text(f"PRAGMA max_page_count = {int(pages or 0) + 4}"))
            with pytest.raises(StorageFullError, match="no room for the photo in the database"):
                DatabasePhotoStore().put(session, encoded("PNG", size=LARGE, seed=2))
        with sessions() as session:
            assert session.scalar(select(func.count()).select_from(Photo)) == 0
    finally:
        engine.dispose()
