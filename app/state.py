"""What one web worker process holds: settings, database, encoder, model registry, checker."""

from __future__ import annotations

from dataclasses import dataclass

from anyio import CapacityLimiter
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from app.outage import OutageLog
from app.recommending import Recommending
from app.registry import ModelRegistry
from app.settings import Settings
from flywheel.review.refiner import Refiner
from flywheel.review.store_checks import StoreChecker
from flywheel.store.photos import PhotoStore
from scanhd.encoders.base import Encoder
from scanhd.profile import SensorProfile


@dataclass
class ServiceState:
    settings: Settings
    engine: Engine
    sessions: sessionmaker[Session]
    profile: SensorProfile
    encoder: Encoder
    photos: PhotoStore
    registry: ModelRegistry
    recommending: Recommending
    checker: StoreChecker
    """Checks feedback and revisions against the reference ``scanhd worker`` stored."""
    refiner: Refiner
    outage: OutageLog
    answer_slots: CapacityLimiter
    """Threads that may compute a recommendation at once (``answer_threads``)."""
