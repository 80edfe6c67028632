"""Samples listed and exported, on a real database (SQLite file and PostgreSQL)."""

from __future__ import annotations

from pathlib import Path

from sqlalchemy.orm import Session, sessionmaker

from flywheel.store import samples
from flywheel.store.database import transaction
from flywheel.store.photo_directory import DirectoryPhotoStore
from tests.flywheel.review.test_queue import add_sample


def test_samples_are_listed_newest_first_by_every_filter_with_the_count_of_all_pages(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    photos = DirectoryPhotoStore(tmp_path / "photos")
    with transaction(sessions) as session:
        rows = [
            add_sample(session, photos, seed, provenance=provenance, key=key)
            for seed, (provenance, key) in enumerate(
                [("world", "a"), ("import", "a"), ("world", "b"), ("world", "a"), ("world", "a")]
            )
        ]
        for row in rows[:2]:
            samples.set_status(session, row, "canonical", actor="test", reason="test")
        ids = [row.id for row in rows]
    newest_first = sorted(
        range(len(rows)), key=lambda index: (-rows[index].created_at.timestamp(), ids[index])
    )
    with sessions() as session:
        everything = samples.list_samples(session)
        assert [row.id for row in everything.samples] == [ids[i] for i in newest_first]
        assert everything.count == 5
        page = samples.list_samples(session, limit=2, offset=1)
        assert [row.id for row in page.samples] == [ids[i] for i in newest_first[1:3]]
        assert page.count == 5
        world_a = samples.list_samples(session, provenance="world", key="a")
        assert {row.id for row in world_a.samples} == {ids[0], ids[3], ids[4]}
        assert world_a.count == 3
        canonical = samples.list_samples(session, status="canonical", provenance="world")
        assert [row.id for row in canonical.samples] == [ids[0]] and canonical.count == 1
        assert samples.list_samples(session, key="absent").count == 0


def test_the_export_reads_canonical_samples_by_key_with_their_photos_media_type(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    photos = DirectoryPhotoStore(tmp_path / "photos")
    with transaction(sessions) as session:
        rows = [add_sample(session, photos, seed, key=key) for seed, key in enumerate("cab")]
        for row in rows[:2]:
            samples.set_status(session, row, "canonical", actor="test", reason="test")
        expected = sorted((row.key, row.id) for row in rows[:2])
    with sessions() as session:
        exported = samples.canonical_with_media_types(session)
    assert [(sample.key, sample.id) for sample, _ in exported] == expected
    assert [media_type for _, media_type in exported] == ["image/jpeg", "image/jpeg"]
