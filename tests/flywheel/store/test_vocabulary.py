"""The store's vocabularies as columns, on a real database (SQLite file and PostgreSQL)."""

from __future__ import annotations

from pathlib import Path

import pytest
from sqlalchemy import text, update
from sqlalchemy.exc import StatementError
from sqlalchemy.orm import Session, sessionmaker

from flywheel.store.database import transaction
from flywheel.store.models import Sample
from flywheel.store.photo_directory import DirectoryPhotoStore
from flywheel.store.vocabulary import Provenance, SampleStatus, Split
from tests.flywheel.review.test_queue import add_sample
from tests.flywheel.store.conftest import sessions as sessions  # the shared database fixture

STORED = text("SELECT status, provenance, split FROM samples WHERE id = :id")


def test_a_vocabulary_column_keeps_the_plain_text_and_reads_back_the_member(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    with transaction(sessions) as session:
        sample_id = add_sample(session, DirectoryPhotoStore(tmp_path / "photos")).id
    with sessions() as session:
        row = session.get_one(Sample, sample_id)
        assert (row.status, row.provenance, row.split) == ("candidate", "world", "train")
        assert row.status is SampleStatus.CANDIDATE
        assert row.provenance is Provenance.WORLD
        assert row.split is Split.TRAIN
        stored = session.execute(STORED, {"id": sample_id}).one()
    assert tuple(stored) == ("candidate", "world", "train")
    assert {type(value) for value in stored} == {str}


@pytest.mark.parametrize("through", ["the row", "an update"])
def test_text_outside_the_vocabulary_is_refused_before_anything_is_written(
    sessions: sessionmaker[Session], tmp_path: Path, through: str
) -> None:
    with transaction(sessions) as session:
        sample_id = add_sample(session, DirectoryPhotoStore(tmp_path / "photos")).id
    refused = pytest.raises(StatementError, match="'archived' is not a valid SampleStatus")
    with refused, transaction(sessions) as session:
        if through == "the row":
            session.get_one(Sample, sample_id).status = "archived"  # type: ignore[assignment]
            session.flush()
        else:
            session.execute(update(Sample).where(Sample.id == sample_id).values(status="archived"))
    with sessions() as session:
        assert session.execute(STORED, {"id": sample_id}).one()[0] == "candidate"
