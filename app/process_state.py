"""What every ScanHD process builds the same way from its settings: the database, the sensor
profile, the encoder and the photo store. The web workers and ``scanhd worker`` both start from
:func:`build_process_state`, so they can never disagree on which store or profile is in use."""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from app.outage import OutageLog
from app.photo_storage import build_photo_store
from app.settings import Settings
from flywheel.store.database import ensure_at_head, make_engine, session_factory
from flywheel.store.photos import PhotoStore
from scanhd.encoders import build_encoder
from scanhd.encoders.base import Encoder
from scanhd.profile import SensorProfile


@dataclass(frozen=True)
class ProcessState:
    settings: Settings
    engine: Engine
    sessions: sessionmaker[Session]
    profile: SensorProfile
    encoder: Encoder
    photos: PhotoStore
    outage: OutageLog


def build_process_state(settings: Settings) -> ProcessState:
    """Connect, check the schema, load the profile, the encoder (weights loaded now, not on the
    first use) and the photo store."""
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    engine = make_engine(settings.resolved_database_url())
    ensure_at_head(engine)
    profile = settings.sensor_profile()
    encoder = build_encoder(
        settings.encoder, clip_model=settings.clip_model, clip_checkpoint=settings.clip_checkpoint
    )
    encoder.encode_texts(["warm up"])
    return ProcessState(
        settings,
        engine,
        session_factory(engine),
        profile,
        encoder,
        build_photo_store(settings, engine),
        OutageLog(settings.database_outage_summary_seconds),
    )
