"""The photo store a deployment's settings ask for, built in one place for every process."""

from __future__ import annotations

from typing import Literal

from sqlalchemy import Engine

from app.settings import Settings
from flywheel.store.photo_database import DatabasePhotoStore
from flywheel.store.photo_directory import DirectoryPhotoStore
from flywheel.store.photos import PhotoStore

PhotoBackend = Literal["database", "directory"]


def build_photo_store(settings: Settings, engine: Engine) -> PhotoStore:
    """The photo store for ``settings`` on the database ``engine`` connects to."""
    return photo_store_of(photo_backend(settings, engine), settings)


def photo_backend(settings: Settings, engine: Engine) -> PhotoBackend:
    """``SCANHD_PHOTO_STORE``, with ``auto`` resolved: the database on PostgreSQL (which
    replicas share), the data directory on SQLite (which is one machine's anyway)."""
    if settings.photo_store != "auto":
        return settings.photo_store
    return "database" if engine.dialect.name == "postgresql" else "directory"


def photo_store_of(backend: PhotoBackend, settings: Settings) -> PhotoStore:
    if backend == "database":
        return DatabasePhotoStore()
    return DirectoryPhotoStore(settings.data_dir / "photos")
