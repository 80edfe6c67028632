"""Every stored row accounted for: what a load was told was stored against what the database
holds, read from the database itself after the run.

A row the service confirmed (a 2xx answer) but the database does not hold is lost; a row the
database holds that no answer confirmed is the service's work whose answer never reached the
client (a request in flight when a worker died, say), which is not a loss.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import select

from benchmarks.traffic import Answer
from flywheel.store.database import make_engine, session_factory
from flywheel.store.models import Feedback, Photo, RecommendationRecord, Sample
from flywheel.store.photo_directory import DirectoryPhotoStore


@dataclass(frozen=True)
class Account:
    """One kind of row: the load's confirmed ids beside the database's."""

    name: str
    confirmed: int
    """Distinct ids the load got a 2xx answer for."""
    stored: int
    """Rows the database holds that the load made."""
    lost: tuple[str, ...]
    """Confirmed ids the database does not hold."""
    unconfirmed: int
    """Stored rows no answer confirmed."""


def account(name: str, confirmed: Iterable[str], stored: Collection[str]) -> Account:
    """Compare the ids the load was told were stored with the ids stored (both deduplicated:
    an idempotent replay confirms the same id twice)."""
    told, held = set(confirmed), set(stored)
    return Account(name, len(told), len(held), tuple(sorted(told - held)), len(held - told))


@dataclass(frozen=True)
class StoredIds:
    recommendations: frozenset[str]
    feedback: frozenset[str]
    samples: frozenset[str]
    """Samples that feedback made (the first start's world samples are not the load's)."""
    photos_without_file: frozenset[str]
    """Photos of stored recommendations whose row exists but whose file does not."""

    def __sub__(self, earlier: StoredIds) -> StoredIds:
        """What was stored since ``earlier`` was read."""
        return StoredIds(
            self.recommendations - earlier.recommendations,
            self.feedback - earlier.feedback,
            self.samples - earlier.samples,
            self.photos_without_file - earlier.photos_without_file,
        )


def read_stored(database_url: str, photo_dir: Path) -> StoredIds:
    engine = make_engine(database_url)
    photos = DirectoryPhotoStore(photo_dir)
    try:
        with session_factory(engine)() as session:
            recommendations = session.scalars(select(RecommendationRecord.id)).all()
            feedback = session.scalars(select(Feedback.id)).all()
            samples = session.scalars(
                select(Sample.id).where(Sample.provenance == "feedback")
            ).all()
            recommended_photos = session.scalars(
                select(Photo)
                .join(RecommendationRecord, RecommendationRecord.photo_sha256 == Photo.sha256)
                .distinct()
            ).all()
            missing = [
                photo.sha256 for photo in recommended_photos if not photos.holds(session, photo)
            ]
    finally:
        engine.dispose()
    return StoredIds(
        frozenset(recommendations), frozenset(feedback), frozenset(samples), frozenset(missing)
    )


def account_rows(answers: Sequence[Answer], stored: StoredIds) -> list[Account]:
    """Recommendations, feedback and the samples feedback made, each against the answers."""
    recommended = [a.id for a in answers if a.kind == "recommend" and a.ok and a.id]
    reported = [a.id for a in answers if a.kind == "feedback" and a.ok and a.id]
    sampled = [a.sample_id for a in answers if a.kind == "feedback" and a.ok and a.sample_id]
    return [
        account("recommendations", recommended, stored.recommendations),
        account("feedback", reported, stored.feedback),
        account("samples (from feedback)", sampled, stored.samples),
    ]


def lost_rows(accounts: Sequence[Account], stored: StoredIds) -> int:
    """Confirmed rows missing, plus stored recommendations whose photo file is missing."""
    return sum(len(entry.lost) for entry in accounts) + len(stored.photos_without_file)
