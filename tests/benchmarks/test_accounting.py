"""The soak's and the chaos run's row accounting, against a real database on each backend."""

from __future__ import annotations

from pathlib import Path

from benchmarks.accounting import account, account_rows, lost_rows, read_stored
from benchmarks.traffic import Answer
from flywheel.store import samples
from flywheel.store.database import make_engine, session_factory, transaction
from flywheel.store.models import Photo
from flywheel.store.photo_directory import DirectoryPhotoStore
from flywheel.store.records import FeedbackInput, record_feedback
from scanhd.profile import SensorProfile
from tests.flywheel.store.conftest import ADVICE, add_recommendation


def test_an_account_names_confirmed_ids_missing_and_counts_replays_once() -> None:
    entry = account("recommendations", ["a", "b", "b", "c"], {"b", "c", "d"})

    assert entry.confirmed == 3  # the replayed "b" is one row
    assert entry.stored == 3
    assert entry.lost == ("a",)
    assert entry.unconfirmed == 1  # "d": stored, its answer never arrived


def test_rows_are_read_back_from_the_database_and_lost_ones_counted(
    backend: str, tmp_path: Path, profile: SensorProfile
) -> None:
    photo_dir = tmp_path / "photos"
    photos = DirectoryPhotoStore(photo_dir)
    engine = make_engine(backend)
    try:
        with transaction(session_factory(engine)) as session:
            kept = add_recommendation(session, photos, seed=1)
            unfiled = add_recommendation(session, photos, seed=2)
            feedback, _ = record_feedback(
                session,
                profile,
                FeedbackInput(kept.id, dict(ADVICE), "ok", None, None),
                key_id=kept.api_key_id,
                actor="cell-1",
            )
            world = samples.SampleInput(
                instruction="check the rim",
                photo_sha256=kept.photo_sha256,
                parameters=dict(ADVICE),
                provenance="world",
            )
            samples.add_sample(session, world, actor="first start", reason="the default world")
            photo = session.get(Photo, unfiled.photo_sha256)
            assert photo is not None
            photos.remove(session, photo)
            ids = (kept.id, unfiled.id, feedback.id, feedback.sample_id, photo.sha256)
    finally:
        engine.dispose()
    kept_id, unfiled_id, feedback_id, sample_id, unfiled_photo = ids

    stored = read_stored(backend, photo_dir)

    assert stored.recommendations == {kept_id, unfiled_id}
    assert stored.feedback == {feedback_id}
    assert stored.samples == {sample_id}  # the world's sample is not the load's
    assert stored.photos_without_file == {unfiled_photo}
    answers = [
        Answer("recommend", 0.0, 0.01, 200, kept_id),
        Answer("recommend", 0.1, 0.01, 200, "never-stored"),
        Answer("recommend", 0.2, 0.01, 503),
        Answer("feedback", 0.3, 0.01, 201, feedback_id, sample_id),
    ]
    accounts = account_rows(answers, stored)
    assert [(entry.name, entry.lost) for entry in accounts] == [
        ("recommendations", ("never-stored",)),
        ("feedback", ()),
        ("samples (from feedback)", ()),
    ]
    assert lost_rows(accounts, stored) == 2  # the unstored id and the missing photo file
    assert (read_stored(backend, photo_dir) - stored).recommendations == frozenset()
