"""Checks of stored samples against the stored reference, on each database backend."""

from __future__ import annotations

import gc
import pickle
import weakref
from collections.abc import Sequence
from pathlib import Path

import pytest
from sqlalchemy.orm import Session, sessionmaker

from flywheel.checks import Embeddings
from flywheel.review.store_checks import StoreChecker, triplet_of
from flywheel.store import check_references, samples
from flywheel.store.database import transaction
from flywheel.store.embeddings import image_embeddings
from flywheel.store.models import Sample
from flywheel.store.photo_directory import DirectoryPhotoStore
from scanhd.arrays import FloatArray
from scanhd.encoders import build_encoder
from scanhd.profile import SensorProfile
from tests.flywheel.store.conftest import sessions as sessions  # the shared database fixture
from tests.photos import encoded

LEVELS = {
    "sampling_frequency": 500,
    "measurement_range_x": "half",
    "exposure_time": 60,
    "cmos_dynamic_range": 5,
    "light_intensity": "normal",
}
KNOWN = ("check the solder joints up close", "measure the whole top surface")
NEW = "inspect the connector pins in detail"


def add_samples(
    sessions: sessionmaker[Session],
    photos: DirectoryPhotoStore,
    instructions: Sequence[str],
    *,
    canonical: bool,
    first_seed: int,
) -> list[str]:
    ids = []
    with transaction(sessions) as session:
        for offset, instruction in enumerate(instructions):
            seed = first_seed + offset
            sample = samples.add_sample(
                session,
                samples.SampleInput(
                    instruction=instruction,
                    photo_sha256=photos.put(session, encoded("PNG", seed=seed)),
                    parameters=dict(LEVELS),
                    provenance="import",
                    key=f"k{seed:03d}",
                ),
                actor="test",
                reason="test",
            )
            if canonical:
                samples.set_status(session, sample, "canonical", actor="test", reason="test")
            ids.append(sample.id)
    return ids


def test_an_instruction_is_encoded_once_for_the_checks_and_not_at_all_when_the_reference_has_it(
    sessions: sessionmaker[Session],
    profile: SensorProfile,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # A revision keeps its instruction, one the reference has mostly seen; encoding it again
    # for each revision once loaded the text model for an import of accepts and revisions.
    photos = DirectoryPhotoStore(tmp_path / "photos")
    encoder = build_encoder("lite")
    add_samples(sessions, photos, KNOWN * 6, canonical=True, first_seed=0)
    worker = StoreChecker(sessions, encoder, profile, photos)
    assert worker.update_reference()
    web = StoreChecker(sessions, encoder, profile, photos)
    web.sync()  # the stored reference, as a web worker or a command loads it
    reference_id = web.reference_id
    assert reference_id is not None and reference_id == worker.reference_id

    encoded_texts: list[list[str]] = []
    encode_texts = encoder.encode_texts

    def counted(texts: Sequence[str]) -> FloatArray:
        encoded_texts.append(list(texts))
        return encode_texts(texts)

    monkeypatch.setattr(encoder, "encode_texts", counted)
    queued = add_samples(sessions, photos, [*KNOWN, NEW, NEW], canonical=False, first_seed=100)
    results = {}
    with sessions() as session:
        for checker in (worker, web):
            for sample_id in queued:
                results[checker, sample_id] = checker.check_sample(
                    session, session.get_one(Sample, sample_id)
                )
    assert encoded_texts == [[NEW], [NEW]]  # once by each checker, for its first check of it

    # What the stored reference gives with every instruction encoded anew.
    with sessions() as session:
        stored = pickle.loads(check_references.read(session, reference_id) or b"")
        rows = [session.get_one(Sample, sample_id) for sample_id in queued]
        fresh = stored.check(
            [triplet_of(row) for row in rows],
            Embeddings(
                image_embeddings(session, rows, encoder, photos),
                encode_texts([row.instruction for row in rows]),
            ),
        )
    expected = [[(r.name, r.passed) for r in report.results] for report in fresh]
    for checker in (worker, web):
        verdicts = [[(r["name"], r["passed"]) for r in results[checker, i]] for i in queued]
        assert verdicts == expected


def test_a_web_worker_frees_the_reference_it_replaces_and_gives_the_memory_back(
    sessions: sessionmaker[Session],
    profile: SensorProfile,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Each retrain brings a new reference of tens of MB to every web worker: the one it replaces
    # must be gone at the swap (not left to the cycle collector) and its pages handed back.
    photos = DirectoryPhotoStore(tmp_path / "photos")
    encoder = build_encoder("lite")
    add_samples(sessions, photos, KNOWN * 3, canonical=True, first_seed=0)
    worker = StoreChecker(sessions, encoder, profile, photos)
    assert worker.update_reference()
    web = StoreChecker(sessions, encoder, profile, photos)
    released: list[int | None] = []
    monkeypatch.setattr(
        "flywheel.review.store_checks.release_free_memory",
        lambda: released.append(web.reference_id) or True,
    )
    web.sync()
    first = web.reference_id
    replaced = weakref.ref(web._checker)
    add_samples(sessions, photos, KNOWN, canonical=True, first_seed=100)
    assert worker.update_reference()
    gc.disable()
    try:
        web.sync()
        assert replaced() is None
    finally:
        gc.enable()
    assert web.reference_id == worker.reference_id != first
    assert released == [first, web.reference_id]  # after each swap, the new one in use
