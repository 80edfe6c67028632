"""Canonical samples put straight into a store, for tests that need a retrain's material."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy.orm import Session

from flywheel.store import samples
from flywheel.store.photos import PhotoStore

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
    split: str = "train",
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
                provenance="import",
                key=f"{key_prefix}{index}",
                split=split,
            ),
            actor="test",
            reason="test",
        )
        samples.set_status(session, row, "canonical", actor="test", reason="test")
