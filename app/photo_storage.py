"""The photo store a deployment's settings ask for, built in one place for every process."""

from __future__ import annotations

from sqlalchemy import Engine

from app.settings import Settings
from flywheel.store.photos import PhotoStore


def build_photo_store(settings: Settings, engine: Engine) -> PhotoStore:
    """The photo store for ``settings`` on the database ``engine`` connects to."""
    return PhotoStore(settings.data_dir / "photos")
