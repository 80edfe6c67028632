"""First start of a service: schema, a default model, an admin key.

Run by ``scanhd serve`` (and so by ``make serve`` and the Docker entrypoint) before uvicorn
starts; every step is skipped when already done, so later starts only check.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import make_url
from sqlalchemy.orm import Session, sessionmaker

from app.photo_storage import build_photo_store
from app.settings import EMBEDDINGS_DIR, Settings
from flywheel.importing import import_dataset, training_rows
from flywheel.models import TrainedModel, train_model
from flywheel.review.store_checks import StoreChecker
from flywheel.store import keys, versions
from flywheel.store.database import (
    make_engine,
    seal_sqlite_file,
    session_factory,
    transaction,
    upgrade,
)
from flywheel.store.vocabulary import Provenance, Role
from flywheel.synth.world import default_world
from scanhd import artifact
from scanhd.dataset import Dataset, read_dataset
from scanhd.encoders import build_encoder
from scanhd.encoders.base import Encoder
from scanhd.encoders.cache import EmbeddingCache
from scanhd.errors import ArtifactError, ScanHDError
from scanhd.profile import DEFAULT_PROFILE, SensorProfile, load_profile
from scanhd.training import TrainingConfig

STORE = "store"
"""The bundle's ready store: a SQLite data dir (database and photos) with the model active and
the world imported, copied by a first start on an empty SQLite data dir."""
PHOTOS = "photos"
DEFAULT_MODEL_NOTE = "default model, trained on the default world at first start"


class DataDirectoryError(ScanHDError):
    """The data directory cannot be created or written by this process."""


@dataclass(frozen=True)
class Prepared:
    active_version: str | None
    """``None`` when the first start had nothing to train on for the configured profile."""
    trained: bool
    admin_key: str | None
    """The plain admin key when this start created it (shown once, never stored)."""


def prepare(settings: Settings, *, progress: bool = True) -> Prepared:
    """Migrate, train and activate a first model if none is active, create an admin key."""
    profile = settings.sensor_profile()  # a bad SCANHD_PROFILE stops the start before anything
    url = settings.resolved_database_url()
    ensure_writable(settings.data_dir)
    copied = _copy_baked_store(settings, profile)
    upgrade(url)  # a copied store made by an older build is migrated to head like any other
    engine = make_engine(url)
    sessions = session_factory(engine)
    try:
        with sessions() as session:
            active = versions.active_version(session)
        trained = copied
        if active is None:
            active = _train_first(settings, profile, sessions, progress)
            trained = active is not None
        admin_key = None
        with transaction(sessions) as session:
            if not keys.has_admin(session):
                _, admin_key = keys.create_key(session, Role.ADMIN, "admin")
    finally:
        engine.dispose()
    return Prepared(active, trained, admin_key)


def _train_first(
    settings: Settings, profile: SensorProfile, sessions: sessionmaker[Session], progress: bool
) -> str | None:
    """Train the first model on ``SCANHD_FIRST_START_DATA`` or, when it is not set, on the
    generated world, which is labelled in the default profile's parameters and levels only: for
    a profile with others there is nothing to train on, and the service starts without a model.
    """
    if settings.first_start_data is not None:
        print(
            f"no active model: training the first model on {settings.first_start_data}",
            file=sys.stderr,
        )
        dataset = read_dataset(settings.first_start_data, profile)
        note = f"first model, trained on {settings.first_start_data} at first start"
        return _train(settings, profile, sessions, dataset, Provenance.IMPORT, note, progress)
    if profile.fingerprint()["parameters"] != load_profile().fingerprint()["parameters"]:
        print(
            f"no active model, and the generated world is labelled for the {DEFAULT_PROFILE} "
            f"profile, not for {profile.name}: set SCANHD_FIRST_START_DATA to a data directory "
            "labelled for it and start again (until then /readyz answers 503)",
            file=sys.stderr,
        )
        return None
    baked = _baked_model_file(settings)
    if baked is None:
        print(
            f"no active model: training the default model on the {settings.first_start_world} "
            "world",
            file=sys.stderr,
        )
    world_root = settings.data_dir if baked is None else baked.parent
    dataset = read_dataset(default_world(world_root, settings.first_start_world), profile)
    return _train(
        settings, profile, sessions, dataset, Provenance.WORLD, DEFAULT_MODEL_NOTE, progress, baked
    )


def _train(
    settings: Settings,
    profile: SensorProfile,
    sessions: sessionmaker[Session],
    dataset: Dataset,
    provenance: Provenance,
    note: str,
    progress: bool,
    baked: Path | None = None,
) -> str:
    """Train on the dataset's training keys (or take the ``baked`` model file trained on them
    by :func:`bake`), activate, and import the dataset into the store.

    The held-out keys (the share the store keeps to score retrained candidates) are left out of
    training, so the promotion test of later retrains measures unseen keys.
    """
    encoder = build_encoder(
        settings.encoder, clip_model=settings.clip_model, clip_checkpoint=settings.clip_checkpoint
    )
    model = None if baked is None else _load_baked(baked, encoder, profile)
    if model is not None and baked is not None:
        # The bundle's embeddings of every photo and instruction: the import computes none.
        _copy_embeddings(baked.parent, settings.data_dir)
    cache = EmbeddingCache(settings.embeddings_dir(), encoder)
    if model is None:
        model = _train_on_training_keys(settings, dataset, profile, encoder, cache, progress)
    return _activate_and_import(
        settings, profile, sessions, dataset, model, encoder, cache, provenance, note, progress
    )


def _activate_and_import(
    settings: Settings,
    profile: SensorProfile,
    sessions: sessionmaker[Session],
    dataset: Dataset,
    model: TrainedModel,
    encoder: Encoder,
    cache: EmbeddingCache,
    provenance: Provenance,
    note: str,
    progress: bool,
) -> str:
    with transaction(sessions) as session:
        versions.add_version(session, model.to_bytes(), model.manifest, note=note)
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
        provenance=provenance,
        actor="first start",
        check=checker.check_batch,
        learned_by=model.version,
        progress=progress,
    )
    print(
        f"the training data in the store: {summary.canonical} canonical, {summary.needs_review} "
        f"queued for review, {summary.holdout} held out",
        file=sys.stderr,
    )
    return model.version


def _train_on_training_keys(
    settings: Settings,
    dataset: Dataset,
    profile: SensorProfile,
    encoder: Encoder,
    cache: EmbeddingCache,
    progress: bool,
) -> TrainedModel:
    training = dataset.subset(training_rows(dataset.column("key")))
    config = TrainingConfig(encoding=settings.first_start_encoding)
    return train_model(training, profile, encoder, cache, config, progress=progress)


def bake(settings: Settings, bundle: Path, *, progress: bool = True) -> TrainedModel:
    """Train the first start's default model ahead of time into ``bundle`` (the image's build
    stage does): the generated world, the embeddings of all its photos and instructions, the
    model artifact, and a ready SQLite store (:data:`STORE`). A first start given the bundle
    (``SCANHD_FIRST_START_BUNDLE``) copies that store on an empty SQLite data dir, or imports
    the rest into its database, instead of training for minutes."""
    profile = settings.sensor_profile()
    dataset = read_dataset(default_world(bundle, settings.first_start_world), profile)
    encoder = build_encoder(
        settings.encoder, clip_model=settings.clip_model, clip_checkpoint=settings.clip_checkpoint
    )
    cache = EmbeddingCache(bundle / EMBEDDINGS_DIR, encoder)
    model = _train_on_training_keys(settings, dataset, profile, encoder, cache, progress)
    # The first start stores every photo's embedding, the held-out ones' too.
    cache.embed_images([sample.image for sample in dataset], progress=progress)
    artifact.save(_bundle_model(bundle, settings), model.recommender, model.manifest)
    _bake_store(settings, profile, bundle, dataset, model, encoder, cache, progress)
    return model


def _bake_store(
    settings: Settings,
    profile: SensorProfile,
    bundle: Path,
    dataset: Dataset,
    model: TrainedModel,
    encoder: Encoder,
    cache: EmbeddingCache,
    progress: bool,
) -> None:
    """The first start's store made ahead of time, without an API key or a service secret
    (each installation makes its own), written whole before it takes its place in the bundle."""
    store = bundle / STORE
    building = bundle / f"{STORE}.building"
    shutil.rmtree(building, ignore_errors=True)
    building.mkdir(parents=True)
    store_settings = settings.model_copy(
        update={"data_dir": building, "database_url": None, "photo_store": "directory"}
    )
    url = store_settings.resolved_database_url()
    upgrade(url)
    engine = make_engine(url)
    try:
        _activate_and_import(
            store_settings,
            profile,
            session_factory(engine),
            dataset,
            model,
            encoder,
            cache,
            Provenance.WORLD,
            DEFAULT_MODEL_NOTE,
            progress,
        )
    finally:
        engine.dispose()
    # One self-contained file: its WAL checkpointed into it, so a plain copy is the whole store.
    seal_sqlite_file(_sqlite_file(store_settings))
    shutil.rmtree(store, ignore_errors=True)
    building.rename(store)


def _copy_baked_store(settings: Settings, profile: SensorProfile) -> bool:
    """Copy the bundle's ready store into an empty SQLite data dir (photos and embeddings first,
    the database last, so a copy cut short is made again by the next start). Only where it
    fits: the data dir's own SQLite file with directory photos, the generated world, the
    default profile, and a baked model this encoder and profile accept. Another database (the
    PostgreSQL of several replicas) imports the bundle's world instead."""
    database = _sqlite_file(settings)
    if (
        settings.database_url is not None
        or settings.photo_store == "database"
        or settings.first_start_data is not None
        or database.exists()
        or profile.fingerprint()["parameters"] != load_profile().fingerprint()["parameters"]
    ):
        return False
    baked = _baked_model_file(settings)
    if baked is None or not (baked.parent / STORE / database.name).is_file():
        return False
    encoder = build_encoder(
        settings.encoder, clip_model=settings.clip_model, clip_checkpoint=settings.clip_checkpoint
    )
    if _load_baked(baked, encoder, profile) is None:
        return False
    store = baked.parent / STORE
    print(f"copying the baked store {store}", file=sys.stderr)
    shutil.copytree(store / PHOTOS, settings.data_dir / PHOTOS, dirs_exist_ok=True)
    _copy_embeddings(baked.parent, settings.data_dir)
    partial = database.with_name(f"{database.name}.partial")
    shutil.copyfile(store / database.name, partial)
    partial.replace(database)
    return True


def _sqlite_file(settings: Settings) -> Path:
    """The SQLite file of the data dir's own database (``database_url`` unset)."""
    return Path(str(make_url(settings.resolved_database_url()).database))


def _copy_embeddings(bundle: Path, data_dir: Path) -> None:
    shutil.copytree(bundle / EMBEDDINGS_DIR, data_dir / EMBEDDINGS_DIR, dirs_exist_ok=True)


def _baked_model_file(settings: Settings) -> Path | None:
    """The bundle's model of the configured world, unless there is none or the first start is
    asked to train (``SCANHD_TRAIN_ON_START``)."""
    if settings.first_start_bundle is None or settings.train_on_start:
        return None
    path = _bundle_model(settings.first_start_bundle, settings)
    if not path.is_file():
        print(f"no baked model {path}", file=sys.stderr)
        return None
    return path


def _load_baked(path: Path, encoder: Encoder, profile: SensorProfile) -> TrainedModel | None:
    """The baked model, or ``None`` (and why) when it was made by another encoder or profile."""
    try:
        baked = artifact.load(path, encoder_fingerprint=encoder.fingerprint(), profile=profile)
    except ArtifactError as error:
        print(f"baked model not used, training instead: {error}", file=sys.stderr)
        return None
    print(f"no active model: importing the baked model {baked.version}", file=sys.stderr)
    return TrainedModel(baked.recommender, baked.manifest)


def _bundle_model(bundle: Path, settings: Settings) -> Path:
    return bundle / f"{settings.first_start_world}.scanhd"


def ensure_writable(data_dir: Path) -> None:
    """Create the data directory and prove this process can write in it, so that a volume owned
    by another user stops the start with the fix instead of a database error in a migration."""
    try:
        data_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=data_dir):
            pass
    except OSError as error:
        uid = os.getuid()
        path = data_dir.resolve()
        raise DataDirectoryError(
            f"data directory {path} is not writable by uid {uid} ({error.strerror}); "
            f"give it to that user, e.g. chown -R {uid} {path}"
        ) from error
