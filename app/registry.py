"""The serving model: one reference to a fully loaded version, swapped atomically.

A version is loaded and checked completely (artifact checksums, encoder fingerprint, sensor
profile) before the reference changes, so a request that already holds the old model finishes
on it and a version that fails to load leaves the old one serving. Each worker process follows
the database's active version with a background poll, woken at once by an activation's
notification on PostgreSQL.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from app.following import Follower
from app.outage import OutageLog
from flywheel.errors import ModelUnavailableError
from flywheel.store import versions
from flywheel.store.database import transaction
from flywheel.store.notifications import MODEL_CHANNEL
from scanhd import artifact
from scanhd.errors import ArtifactError
from scanhd.profile import SensorProfile
from scanhd.recommender import ScanHDRecommender

logger = logging.getLogger("scanhd.registry")


@dataclass(frozen=True)
class LoadedModel:
    version: str
    recommender: ScanHDRecommender
    manifest: dict[str, Any]


class ModelRegistry:
    """Holds the active :class:`LoadedModel` of this process."""

    def __init__(
        self,
        sessions: sessionmaker[Session],
        encoder_fingerprint: str,
        profile: SensorProfile,
        outage: OutageLog,
    ) -> None:
        self._sessions = sessions
        self._encoder_fingerprint = encoder_fingerprint
        self._profile = profile
        self._current: LoadedModel | None = None
        self._load_lock = threading.Lock()
        self._refused: set[str] = set()
        self._outage = outage
        self._follower: Follower | None = None

    @property
    def current(self) -> LoadedModel:
        """The serving model; requests read this once and keep using what they got."""
        model = self._current
        if model is None:
            raise ModelUnavailableError("no model version is loaded yet")
        return model

    @property
    def loaded(self) -> bool:
        return self._current is not None

    def load(self, version: str) -> LoadedModel:
        """Read a version's artifact from the database and check it fully (no swap)."""
        with self._sessions() as session:
            row = versions.get_version(session, version, with_artifact=True)
            data = row.artifact
        loaded = artifact.load(
            data, encoder_fingerprint=self._encoder_fingerprint, profile=self._profile
        )
        if loaded.version != version:
            raise ArtifactError(
                f"model version {version}: its artifact describes version {loaded.version}"
            )
        return LoadedModel(version, loaded.recommender, loaded.manifest)

    def activate(self, version: str, actor: str) -> LoadedModel:
        """Load ``version``, then make it the active one for every replica and swap here."""
        with self._load_lock:
            model = self.load(version)
            with transaction(self._sessions) as session:
                versions.set_active(session, version, actor)
            self._current = model
            self._refused.discard(version)
        logger.info("activated model version %s", version)
        return model

    def sync(self) -> None:
        """Follow the database's active version; a version that fails to load is skipped."""
        with self._sessions() as session:
            active = versions.active_version(session)
        if active is None or active in self._refused:
            return
        current = self._current
        if current is not None and current.version == active:
            return
        with self._load_lock:
            try:
                self._current = self.load(active)
            except ArtifactError as exc:
                self._refused.add(active)
                logger.error("model version %s refused, keeping the old one: %s", active, exc)
                return
        logger.info("now serving model version %s", active)

    def follow(self, interval_s: float) -> None:
        """Start a thread that calls :meth:`sync` every ``interval_s`` seconds and whenever a
        version is activated (on PostgreSQL)."""
        if self._follower is None:
            engine = self._sessions.kw["bind"]
            self._follower = Follower(
                "model follower", self.sync, interval_s, engine, self._outage, MODEL_CHANNEL
            )
        self._follower.start()

    def stop(self) -> None:
        if self._follower is not None:
            self._follower.stop()
