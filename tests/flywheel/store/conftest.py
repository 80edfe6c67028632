"""A migrated database on each backend, with the rows a recommendation needs."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from sqlalchemy.orm import Session, sessionmaker

from flywheel.store import keys, versions
from flywheel.store.database import make_engine, session_factory, transaction
from flywheel.store.models import RecommendationRecord
from flywheel.store.photo_directory import DirectoryPhotoStore
from flywheel.store.photos import PhotoStore
from tests.photos import encoded

ADVICE = {
    "sampling_frequency": 1000,
    "measurement_range_x": "quarter",
    "exposure_time": 120,
    "cmos_dynamic_range": 9,
    "light_intensity": "normal",
}


@pytest.fixture
def sessions(backend: str) -> Iterator[sessionmaker[Session]]:
    engine = make_engine(backend)
    try:
        yield session_factory(engine)
    finally:
        engine.dispose()


def manifest(
    version: str, *, fingerprint: str = "lite:test", parent: str | None = None
) -> dict[str, Any]:
    """The manifest fields the registry tables keep."""
    return {
        "version": version,
        "parent": parent,
        "encoder": {"name": "lite", "fingerprint": fingerprint},
        "profile": {"name": "keyence-ljx8200"},
        "training": {"samples": 12},
        "metrics": {"validation": {"average": {"exact": 61.5}}},
    }


def add_recommendation(
    session: Session, photos: PhotoStore, *, seed: int = 0, cell_id: str | None = None
) -> RecommendationRecord:
    """A stored recommendation (key, model version, photo) advising :data:`ADVICE`."""
    if versions.active_version(session) is None:
        versions.add_version(session, b"artifact", manifest("v1"))
        versions.set_active(session, "v1", "test")
    key, _ = keys.create_key(session, "cell", f"cell-{seed}")
    data = encoded("JPEG", seed=seed)
    sha256 = photos.put(session, data)
    record = RecommendationRecord(
        api_key_id=key.id,
        cell_id=cell_id,
        photo_sha256=sha256,
        instruction="check the solder joints up close",
        model_version="v1",
        parameters={
            name: {"value": value, "scores": {str(value): 0.5}, "margin": 0.2}
            for name, value in ADVICE.items()
        },
        review_recommended=False,
        latency_ms=3.0,
    )
    session.add(record)
    session.flush()
    return record


@pytest.fixture
def recommendation(sessions: sessionmaker[Session], tmp_path: Any) -> RecommendationRecord:
    with transaction(sessions) as session:
        return add_recommendation(session, DirectoryPhotoStore(tmp_path / "photos"))
