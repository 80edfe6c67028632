"""Retrains of a model whose photo reader learns from relit photos (``relit_views``): the relit
embeddings of the stored training photos reach its fit, computed through the embedding cache."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from flywheel.importing import import_dataset, training_rows
from flywheel.models import TrainedModel, train_model
from flywheel.retraining import Retrainer, RetrainPolicy
from flywheel.store import samples, versions
from flywheel.store.database import make_engine, session_factory, transaction
from flywheel.store.models import Sample
from flywheel.store.photo_database import DatabasePhotoStore
from flywheel.store.vocabulary import Provenance, RetrainKind, RetrainStatus, SampleStatus, Split
from scanhd import artifact
from scanhd.dataset import Dataset, read_dataset
from scanhd.encoders import LiteEncoder
from scanhd.encoders.cache import EmbeddingCache
from scanhd.profile import SensorProfile
from scanhd.training import TrainingConfig
from tests.canonical import add_canonical_samples

RELIT_VIEWS = 2
ALWAYS_PROMOTED = RetrainPolicy(tolerance_points=100)
"""The tests ask whether a retrain completes, not whether the small world's gate passes it."""


@pytest.fixture(scope="module")
def encoder() -> LiteEncoder:
    return LiteEncoder()


WORLD_KEYS = 8
"""Keys of the small world the store holds: enough for every reader, few to keep the test quick."""


@pytest.fixture(scope="module")
def world(small_world: Path, profile: SensorProfile) -> Dataset:
    dataset = read_dataset(small_world, profile)
    kept = sorted(set(dataset.column("key")))[:WORLD_KEYS]
    return dataset.subset(np.flatnonzero(np.isin(dataset.column("key"), kept)))


@pytest.fixture(scope="module")
def relit_model(
    world: Dataset,
    profile: SensorProfile,
    encoder: LiteEncoder,
    tmp_path_factory: pytest.TempPathFactory,
) -> TrainedModel:
    """A slots model trained outside the flywheel (as ``scanhd train --relit-views 2`` does)
    on the world's training keys, with an embedding cache of its own."""
    cache = EmbeddingCache(tmp_path_factory.mktemp("training-embeddings"), encoder)
    config = TrainingConfig(dim=2048, epochs=2, relit_views=RELIT_VIEWS)
    training = world.subset(training_rows(world.column("key")))
    return train_model(training, profile, encoder, cache, config, progress=False)


def test_a_retrain_of_a_relit_model_fits_its_reader_on_the_stored_photos_relit(
    backend: str,
    tmp_path: Path,
    world: Dataset,
    relit_model: TrainedModel,
    profile: SensorProfile,
    encoder: LiteEncoder,
) -> None:
    engine = make_engine(backend)
    try:
        sessions = session_factory(engine)
        photos = DatabasePhotoStore()
        with transaction(sessions) as session:
            versions.add_version(session, relit_model.to_bytes(), relit_model.manifest)
            versions.set_active(session, relit_model.version, "test")
        # The worker's cache is not the training's (another machine): every relit photo is
        # computed from the photo store.
        cache = EmbeddingCache(tmp_path / "worker-embeddings", encoder)
        import_dataset(
            sessions,
            photos,
            world,
            cache.embed_images([sample.image for sample in world]),
            provenance=Provenance.WORLD,
            actor="test",
            progress=False,
        )
        with transaction(sessions) as session:  # accepted as they came
            for row in session.scalars(select(Sample)):
                samples.set_status(
                    session, row, SampleStatus.CANONICAL, actor="test", reason="test"
                )
        retrainer = Retrainer(sessions, encoder, profile, photos, ALWAYS_PROMOTED, cache=cache)

        # The version was registered from outside, so the incremental retrain asked for runs
        # as a full fit, which refits the photo reader.
        job = retrainer.run(RetrainKind.INCREMENTAL, "test")
        assert job.status == RetrainStatus.PROMOTED, job.report
        assert job.kind == RetrainKind.FULL
        full = loaded_active(sessions)
        assert full.manifest["hyperparameters"]["relit_views"] == RELIT_VIEWS
        assert full.recommender.hyperparameters.relit_views == RELIT_VIEWS
        assert_relit_photos_cached(sessions, cache)

        # Then an incremental one adds a sample to the memories with the readers as they are.
        with transaction(sessions) as session:
            add_canonical_samples(session, photos, [world.samples[0].image.read_bytes()])
        job = retrainer.run(RetrainKind.INCREMENTAL, "test")
        assert job.status == RetrainStatus.PROMOTED, job.report
        assert job.kind == RetrainKind.INCREMENTAL
        assert job.report["changes"]["learned"] == 1
        assert loaded_active(sessions).manifest["hyperparameters"]["relit_views"] == RELIT_VIEWS
    finally:
        engine.dispose()


def loaded_active(sessions: sessionmaker[Session]) -> artifact.ModelArtifact:
    with sessions() as session:
        active = versions.active_version(session)
        assert active is not None
        stored = versions.get_version(session, active, with_artifact=True)
    return artifact.load(stored.artifact)


def assert_relit_photos_cached(sessions: sessionmaker[Session], cache: EmbeddingCache) -> None:
    """Every canonical training photo's relit variants are in ``cache``: asking for them again
    decodes no photo."""
    with sessions() as session:
        sha256s = session.scalars(
            select(Sample.photo_sha256)
            .where(Sample.status == SampleStatus.CANONICAL, Sample.split == Split.TRAIN)
            .distinct()
        ).all()

    def no_decoding(digest: bytes) -> None:
        raise AssertionError(f"photo {digest.hex()} was not cached")

    relit = cache.embed_relit_photos(
        [bytes.fromhex(sha256) for sha256 in sha256s],
        no_decoding,  # type: ignore[arg-type]
        RELIT_VIEWS,
        TrainingConfig().relighting_strength,
    )
    assert relit.shape == (len(sha256s), RELIT_VIEWS, cache.encoder.image_dim)
