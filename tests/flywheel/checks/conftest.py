"""The small world with its embeddings, and hand-made parts shared by the check tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from flywheel.checks.triplets import Embeddings, Triplet, embed_triplets, read_triplets
from scanhd.encoders import LiteEncoder
from scanhd.encoders.cache import EmbeddingCache
from scanhd.profile import SensorProfile, load_profile

CANONICAL = {
    "sampling_frequency": 1000,
    "measurement_range_x": "quarter",
    "exposure_time": 120,
    "cmos_dynamic_range": 9,
    "light_intensity": "normal",
}
"""Canonical parameters of a close look at the green PCB's solder joints (small, mixed)."""

SOLDER_SLOTS = {
    "task": "local_detail",
    "coverage": "local",
    "target": "solder joints",
    "detail": "fine",
}


@pytest.fixture(scope="session")
def profile() -> SensorProfile:
    return load_profile()


@pytest.fixture(scope="session")
def small_triplets(small_world: Path) -> tuple[Triplet, ...]:
    return read_triplets(small_world)


@pytest.fixture(scope="session")
def small_embeddings(
    small_world: Path, small_triplets: tuple[Triplet, ...], tmp_path_factory: pytest.TempPathFactory
) -> Embeddings:
    cache = EmbeddingCache(tmp_path_factory.mktemp("embeddings"), LiteEncoder())
    return embed_triplets(small_triplets, cache, str(small_world))
