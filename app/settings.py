"""The service's settings: one class, read from ``SCANHD_*`` environment variables."""

from __future__ import annotations

from datetime import timedelta
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from flywheel.retraining import RetrainPolicy
from flywheel.store.database import sqlite_url
from scanhd.errors import ProfileError
from scanhd.profile import DEFAULT_PROFILE, SensorProfile, load_profile

EMBEDDINGS_DIR = "embeddings"
"""The embedding cache's folder in a data directory (and in the image's baked bundle)."""


class Settings(BaseSettings):
    """Everything a deployment may change; each field is ``SCANHD_<FIELD NAME>``."""

    model_config = SettingsConfigDict(env_prefix="SCANHD_", extra="ignore", env_ignore_empty=True)

    data_dir: Path = Path("var")
    """Where photos, the embedding cache, the default world and (by default) the database live."""

    database_url: str | None = None
    """SQLAlchemy URL; empty means the SQLite file ``<data_dir>/scanhd.db``. For several replicas
    or cells use PostgreSQL, e.g. ``postgresql+psycopg://scanhd:...@db:5432/scanhd``."""

    photo_store: Literal["auto", "database", "directory"] = "auto"
    """Where photo bytes are kept: ``database`` (in their own table, shared by every replica on
    the database), ``directory`` (files under ``<data_dir>/photos``, one machine's); ``auto`` is
    ``database`` on PostgreSQL and ``directory`` on SQLite. ``scanhd photos migrate`` moves the
    photos when it changes."""

    profile: str = DEFAULT_PROFILE
    """The sensor profile: the name of a bundled one (``scanhd/profiles/``) or the path of a
    JSON file of the same shape. It sets the parameters, their levels and rules everywhere: the
    answers, the checks of feedback and verdicts, the OpenAPI document, the first start."""

    first_start_data: Path | None = None
    """A data directory (``manifest.jsonl`` and its photos, as ``scanhd train --data`` reads)
    that the first start trains the first model on and imports into the store, instead of the
    generated world. The world is labelled for the default profile only, so a profile with other
    parameters or levels needs this to get a model at first start."""

    first_start_world: Literal["default", "small"] = "default"
    """Which generated world the first start trains the default model on (``small``: 486
    samples, for trying things out)."""

    first_start_bundle: Path | None = None
    """A directory made by ``scanhd bake`` (the Docker image's build stage): the generated world,
    its embeddings and the default model trained on it, which the first start imports in seconds
    instead of training. Used only for the generated world it was made for, and only when the
    encoder and profile match; otherwise the first start trains."""

    train_on_start: bool = False
    """Train the first start's model here even when ``first_start_bundle`` holds one."""

    first_start_encoding: Literal["slots", "projection"] = "slots"
    """How the first start's model encodes a photo and an instruction: ``slots`` reads the
    intent slots, object and surface (it needs annotated samples of a few dozen keys or more to
    learn its readers), ``projection`` projects the embeddings themselves."""

    encoder: Literal["lite", "clip"] = "lite"
    """Embedding model: ``lite`` (MiniLM + photometric descriptor) or ``clip`` (open_clip)."""

    clip_model: str | None = None
    """open_clip architecture name or model-config JSON path (``clip`` only)."""

    clip_checkpoint: Path | None = None
    """Local open_clip weights file (``clip`` only); weights are never downloaded."""

    host: str = "127.0.0.1"
    """Address to bind; loopback unless the deployment says otherwise."""

    port: int = Field(8000, ge=1, le=65535)
    """TCP port."""

    workers: int = Field(1, ge=1, le=64)
    """uvicorn worker processes; each loads the active model."""

    run_worker: bool = True
    """Whether ``scanhd serve`` also starts ``scanhd worker`` (retrains, the checks' reference,
    the live review triage) as a child it restarts if it dies: one command on one machine. Set
    false on API replicas when one ``scanhd worker`` runs beside them."""

    max_image_bytes: int = Field(10 * 1024 * 1024, ge=1024)
    """Largest accepted photo upload; larger bodies get 413 before they are read."""

    max_image_pixels: int = Field(40_000_000, ge=1)
    """Largest accepted photo in pixels (guards against decompression bombs)."""

    body_timeout_s: float = Field(10.0, gt=0, le=300)
    """Longest wait for the next piece of a request body before the request is answered 408.
    It bounds a pause, not the whole upload, so a slow link still gets a 10 MB photo through;
    on a plant network a live client pauses only while TCP resends a lost segment (well under
    10 s for the first several tries), while a stalled one no longer holds its connection."""

    max_inflight: int = Field(8, ge=1, le=10_000)
    """Requests one worker answers at once; beyond them it answers 503 with ``Retry-After`` at
    once instead of queueing (health checks and metrics are never refused). A worker has one
    core's worth of work, so requests admitted beyond a few only wait behind each other: answered
    one at a time (``answer_threads``) at about 12 ms of CPU each, 8 kept the p99 of accepted
    requests at 183 ms at concurrency 32 (``make bench``), under the 250 ms a cell can afford,
    and does not refuse the 4 requests per worker of 8 steady clients."""

    answer_threads: int = Field(1, ge=1, le=64)
    """Recommendations one worker computes at once; the others wait their turn, first come first
    served. An answer is CPU work, and a worker has about one core: threads beyond it share the
    interpreter lock, which makes every answer slower and the slowest much slower."""

    model_poll_seconds: float = Field(0.5, gt=0, le=5)
    """How often each worker checks which model version is active."""

    text_cache_size: int = Field(4096, ge=0)
    """Instructions whose embeddings each worker keeps (cell instructions repeat)."""

    log_level: str = "INFO"
    """Level of the JSON log lines on stderr."""

    review_lease_minutes: float = Field(15.0, gt=0, le=24 * 60)
    """How long a reviewer's claim on a review item lasts before it returns to the queue."""

    review_session_hours: float = Field(8.0, gt=0, le=30 * 24)
    """How long a sign-in to the review page lasts (a working shift); the reviewer then signs in
    again. Signing out or revoking the key ends it at once."""

    review_round_limit: int = Field(3, ge=1, le=20)
    """Review rounds after which a revision that still fails a check is rejected."""

    review_live_per_hour: int = Field(30, ge=0)
    """Flagged live answers of one cell that may become review items per clock hour, the least
    certain first (0: none). A cell scanning a part a minute has about 20 flagged answers an
    hour (a third of the default model's answers on held-out keys are flagged), so all of them
    get in; a cell in a fault or a load test adds at most half an hour of a reviewer's work at a
    minute an item."""

    review_live_poll_seconds: float = Field(5.0, gt=0, le=300)
    """How often ``scanhd worker`` decides the flagged live answers of closed five-minute
    windows."""

    photo_url_secret: SecretStr | None = None
    """Key of the HMAC that signs the photo links of exported Label Studio tasks. Empty: a
    random key generated on first need and kept in the database, which every replica shares."""

    photo_url_days: float = Field(7.0, gt=0, le=90)
    """How long a signed photo link works: a reviewer's working week on one export."""

    labelstudio_origins: str = ""
    """Comma-separated origins of Label Studio servers (``https://ls.plant:8080``) whose pages
    may load photos across origins (CORS on the photo route); none by default."""

    retrain_tolerance_points: float = Field(0.5, ge=0)
    """Drop of held-out average Exact (points) that always promotes a retrained model."""

    retrain_noise_z: float = Field(1.645, ge=0)
    """Standard errors of the paired held-out differences by which a larger drop still
    promotes it (0: the tolerance alone)."""

    retrain_after_samples: int = Field(1, ge=0)
    """Start an incremental retrain once this many samples became canonical or were rejected
    since the last one (0: never on count)."""

    retrain_every_minutes: float = Field(0, ge=0)
    """Also retrain on this period when anything changed (0: never on time)."""

    retrain_heartbeat_seconds: float = Field(10.0, gt=0, le=600)
    """How often a running retrain renews its lease (one small UPDATE; 10 s costs nothing next
    to a retrain and lets the takeover time stay short)."""

    retrain_takeover_seconds: float = Field(60.0, gt=0, le=3600)
    """How long after a retrain's last heartbeat the next worker takes its lease over, marks
    its job ``abandoned`` and runs a retry of it. At least twice the heartbeat; 60 s is six
    missed beats, so a slow commit or a database restart does not take over a live retrain,
    while a killed one blocks retraining for a minute."""

    database_outage_summary_seconds: float = Field(60.0, gt=0)
    """While the database is unreachable, how often each worker logs a count of what failed;
    the outage's start (with its cause) and its end are logged once each."""

    @model_validator(mode="after")
    def _takeover_outlasts_heartbeats(self) -> Settings:
        if self.retrain_takeover_seconds < 2 * self.retrain_heartbeat_seconds:
            raise ValueError(
                "retrain_takeover_seconds must be at least twice retrain_heartbeat_seconds, "
                "or one late heartbeat lets a second retrain take over a running one"
            )
        return self

    def review_lease(self) -> timedelta:
        return timedelta(minutes=self.review_lease_minutes)

    def review_session(self) -> timedelta:
        return timedelta(hours=self.review_session_hours)

    def photo_url_key(self) -> str | None:
        return self.photo_url_secret.get_secret_value() if self.photo_url_secret else None

    def photo_url_lifetime(self) -> timedelta:
        return timedelta(days=self.photo_url_days)

    def labelstudio_origin_list(self) -> list[str]:
        return [
            origin.strip().rstrip("/")
            for origin in self.labelstudio_origins.split(",")
            if origin.strip()
        ]

    def retrain_policy(self) -> RetrainPolicy:
        return RetrainPolicy(
            tolerance_points=self.retrain_tolerance_points,
            noise_z=self.retrain_noise_z,
            heartbeat=timedelta(seconds=self.retrain_heartbeat_seconds),
            takeover=timedelta(seconds=self.retrain_takeover_seconds),
        )

    def sensor_profile(self) -> SensorProfile:
        """The configured sensor profile; one that cannot be loaded names this setting."""
        try:
            return load_profile(self.profile)
        except ProfileError as error:
            raise ProfileError(
                f"SCANHD_PROFILE={self.profile}", error.field, error.reason
            ) from error

    def resolved_database_url(self) -> str:
        return self.database_url or sqlite_url(self.data_dir / "scanhd.db")

    def embeddings_dir(self) -> Path:
        """The embedding cache every process of this deployment shares."""
        return self.data_dir / EMBEDDINGS_DIR


def get_settings() -> Settings:
    """Read the settings from the environment (called by the app factory, not at import)."""
    return Settings()
