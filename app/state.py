"""What one worker process holds: settings, database, encoder, model registry."""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from app.flywheel_runtime import FlywheelRuntime
from app.live_reviews import LiveReviewTriage
from app.outage import OutageLog
from app.recommending import Recommending
from app.registry import ModelRegistry
from app.settings import Settings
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
    flywheel: FlywheelRuntime
    outage: OutageLog
    live_reviews: LiveReviewTriage
