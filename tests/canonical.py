"""Canonical samples put straight into a store, for tests that need a retrain's material."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from sqlalchemy.orm import Session

from flywheel.store import samples
from flywheel.store.database import make_engine, session_factory, transaction
from flywheel.store.photo_database import DatabasePhotoStore
from flywheel.store.photos import PhotoStore
from flywheel.store.vocabulary import Provenance, SampleStatus, Split
from scanhd.profile import SensorProfile

INSTRUCTION = "check the solder joints up close"
PARAMETERS = {
    "sampling_frequency": 1000,
    "measurement_range_x": "quarter",
    "exposure_time": 120,
    "cmos_dynamic_range": 9,
    "light_intensity": "normal",
}


def add_canonical_samples(
    session: Session,
    photos: PhotoStore,
    images: Sequence[bytes],
    *,
    split: Split = Split.TRAIN,
    key_prefix: str = "k",
) -> None:
    """One canonical sample of each image, under keys ``<key_prefix><index>``."""
    for index, data in enumerate(images):
        row = samples.add_sample(
            session,
            samples.SampleInput(
                instruction=INSTRUCTION,
                photo_sha256=photos.put(session, data),
                parameters=dict(PARAMETERS),
                provenance=Provenance.IMPORT,
                key=f"{key_prefix}{index}",
                split=split,
            ),
            actor="test",
            reason="test",
        )
        samples.set_status(session, row, SampleStatus.CANONICAL, actor="test", reason="test")


def add_canonical_samples_at(url: str, photos: Sequence[Path], split: Split) -> None:
    """:func:`add_canonical_samples` of ``photos`` into the database at ``url``, with the
    photos in the database (as replicas on PostgreSQL keep them), under keys ``<split>-<i>``."""
    engine = make_engine(url)
    try:
        with transaction(session_factory(engine)) as session:
            add_canonical_samples(
                session,
                DatabasePhotoStore(),
                [path.read_bytes() for path in photos],
                split=split,
                key_prefix=f"{split}-",
            )
    finally:
        engine.dispose()


def another_level(profile: SensorProfile, name: str, value: object) -> object:
    """A level of parameter ``name`` other than ``value`` (compared as text: an answer's JSON
    and a typed level both match)."""
    return next(level for level in profile.spec(name).levels if str(level) != str(value))
