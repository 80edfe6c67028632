"""First start of a service: schema, a default model, an admin key.

Run by ``scanhd serve`` (and so by ``make serve`` and the Docker entrypoint) before uvicorn
starts; every step is skipped when already done, so later starts only check.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

from sqlalchemy.orm import Session, sessionmaker

from app.photo_storage import build_photo_store
from app.settings import Settings
from flywheel.importing import import_dataset, training_rows
from flywheel.models import train_model
from flywheel.review.store_checks import StoreChecker
from flywheel.store import keys, versions
from flywheel.store.database import make_engine, session_factory, transaction, upgrade
from flywheel.synth.world import default_world
from scanhd.dataset import read_dataset
from scanhd.encoders import build_encoder
from scanhd.encoders.cache import EmbeddingCache
from scanhd.profile import load_profile
from scanhd.training import TrainingConfig

DEFAULT_MODEL_NOTE = "default model, trained on the default world at first start"


@dataclass(frozen=True)
class Prepared:
    active_version: str
    trained: bool
    admin_key: str | None
    """The plain admin key when this start created it (shown once, never stored)."""


def prepare(settings: Settings, *, progress: bool = True) -> Prepared:
    """Migrate, train and activate a default model if none is active, create an admin key."""
    url = settings.resolved_database_url()
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    upgrade(url)
    engine = make_engine(url)
    sessions = session_factory(engine)
    try:
        with sessions() as session:
            active = versions.active_version(session)
        trained = active is None
        if active is None:
            active = _train_default(settings, sessions, progress)
        admin_key = None
        with transaction(sessions) as session:
            if not keys.has_admin(session):
                _, admin_key = keys.create_key(session, "admin", "admin")
    finally:
        engine.dispose()
    return Prepared(active, trained, admin_key)


def _train_default(settings: Settings, sessions: sessionmaker[Session], progress: bool) -> str:
    """Train on the default world's training keys, activate, and import the world into the store.

    The held-out keys (the share the store keeps to score retrained candidates) are left out of
    training, so the promotion test of later retrains measures unseen keys.
    """
    print(
        f"no active model: training the default model on the {settings.first_start_world} world",
        file=sys.stderr,
    )
    profile = load_profile()
    dataset = read_dataset(default_world(settings.data_dir, settings.first_start_world), profile)
    encoder = build_encoder(
        settings.encoder, clip_model=settings.clip_model, clip_checkpoint=settings.clip_checkpoint
    )
    cache = EmbeddingCache(settings.data_dir / "embeddings", encoder)
    training = dataset.subset(training_rows(dataset.column("key")))
    config = TrainingConfig(encoding=settings.first_start_encoding)
    model = train_model(training, profile, encoder, cache, config, progress=progress)
    with transaction(sessions) as session:
        versions.add_version(session, model.to_bytes(), model.manifest, note=DEFAULT_MODEL_NOTE)
        versions.set_active(session, model.version, "first start")
    print(
        f"model {model.version} active (validation average Exact {model.validation_exact:.1f}%)",
        file=sys.stderr,
    )
    photos = build_photo_store(settings, sessions.kw["bind"])
    checker = StoreChecker(sessions, encoder, profile, photos)
    summary = import_dataset(
        sessions,
        photos,
        dataset,
        cache.embed_images([sample.image for sample in dataset], progress=progress),
        provenance="world",
        actor="first start",
        check=checker.check_batch,
        learned_by=model.version,
        progress=progress,
    )
    print(
        f"default world in the store: {summary.canonical} canonical, {summary.needs_review} "
        f"queued for review, {summary.holdout} held out",
        file=sys.stderr,
    )
    return model.version
