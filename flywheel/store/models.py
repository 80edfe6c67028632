"""The relational schema, as SQLAlchemy 2 typed models.

The schema itself is created and changed only by the Alembic migrations in ``migrations/``;
these classes must agree with the head revision (a test compares them).
"""

from __future__ import annotations

import uuid
from datetime import UTC, datetime
from enum import StrEnum
from typing import Any, TypeVar

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    TypeDecorator,
    false,
    text,
)
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

from flywheel.store.vocabulary import (
    PENDING_RETRAIN_STATUSES,
    ContributionAction,
    Decision,
    Outcome,
    Provenance,
    RetrainKind,
    RetrainStatus,
    ReviewSource,
    ReviewStatus,
    Role,
    SampleStatus,
    Split,
    Triage,
)


def utc_now() -> datetime:
    return datetime.now(UTC)


def new_id() -> str:
    return uuid.uuid4().hex


class UTCDateTime(TypeDecorator[datetime]):
    """Timezone-aware UTC timestamps on every backend (SQLite keeps no zone of its own)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is not None and value.tzinfo is None:
            raise ValueError("timestamps must be timezone-aware")
        return None if value is None else value.astimezone(UTC)

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


Member = TypeVar("Member", bound=StrEnum)


class Vocabulary(TypeDecorator[Member]):
    """A column of one vocabulary: stored as the member's text (a plain ``VARCHAR``, so rows
    and schema are those of a string column), read back as the member; text outside the
    vocabulary is refused before it is written."""

    impl = String
    cache_ok = True

    def __init__(self, vocabulary: type[Member], length: int) -> None:
        super().__init__(length)
        self.vocabulary = vocabulary

    def process_bind_param(self, value: str | None, dialect: Dialect) -> str | None:
        return None if value is None else self.vocabulary(value).value

    def process_result_value(self, value: str | None, dialect: Dialect) -> Member | None:
        return None if value is None else self.vocabulary(value)


class Base(DeclarativeBase):
    pass


class ApiKey(Base):
    """An API key: only a hash of its secret is kept."""

    __tablename__ = "api_keys"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    name: Mapped[str] = mapped_column(String(100))
    role: Mapped[Role] = mapped_column(Vocabulary(Role, 20))
    prefix: Mapped[str] = mapped_column(String(16), unique=True)
    secret_sha256: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utc_now)
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime, default=None)
    # A cell key reads, and gives feedback on, only its own recommendations unless granted all.
    sees_all_cells: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())


class ReviewSession(Base):
    """A signed-in review page: the sha256 of the random token its cookie holds, never the key."""

    __tablename__ = "review_sessions"

    token_sha256: Mapped[str] = mapped_column(String(64), primary_key=True)
    api_key_id: Mapped[int] = mapped_column(ForeignKey("api_keys.id"), index=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utc_now)
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime, index=True)


class ModelVersion(Base):
    """A trained model: its artifact bytes live here so every replica can load them."""

    __tablename__ = "model_versions"

    version: Mapped[str] = mapped_column(String(64), primary_key=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utc_now)
    parent: Mapped[str | None] = mapped_column(String(64), default=None)
    encoder_name: Mapped[str] = mapped_column(String(50))
    encoder_fingerprint: Mapped[str] = mapped_column(String(128))
    profile_name: Mapped[str] = mapped_column(String(100))
    samples: Mapped[int] = mapped_column(Integer)
    metrics: Mapped[dict[str, Any]] = mapped_column(JSON)
    note: Mapped[str | None] = mapped_column(Text, default=None)
    artifact_sha256: Mapped[str] = mapped_column(String(64))
    artifact: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)


class ActiveModel(Base):
    """The one row that names the serving version; activation updates only this row."""

    __tablename__ = "active_model"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    version: Mapped[str] = mapped_column(ForeignKey("model_versions.version"))
    activated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utc_now)
    activated_by: Mapped[str] = mapped_column(String(100))


class Photo(Base):
    """A stored photo, addressed by the sha256 of its bytes (kept by the photo store's backend:
    a file in the data dir, or :class:`PhotoChunk` rows)."""

    __tablename__ = "photos"

    sha256: Mapped[str] = mapped_column(String(64), primary_key=True)
    media_type: Mapped[str] = mapped_column(String(50))
    size_bytes: Mapped[int] = mapped_column(Integer)
    width: Mapped[int] = mapped_column(Integer)
    height: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utc_now)


class PhotoChunk(Base):
    """A piece of a photo's bytes, for the database photo store: in a table of its own, so no
    query of photos, samples or recommendations ever reads them."""

    __tablename__ = "photo_chunks"

    sha256: Mapped[str] = mapped_column(
        ForeignKey("photos.sha256", ondelete="CASCADE"), primary_key=True
    )
    seq: Mapped[int] = mapped_column(Integer, primary_key=True)
    data: Mapped[bytes] = mapped_column(LargeBinary)


class RecommendationRecord(Base):
    """One answered ``/v1/recommend`` request."""

    __tablename__ = "recommendations"
    __table_args__ = (Index("ix_recommendations_review_triage", "review_triage", "created_at"),)

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utc_now)
    api_key_id: Mapped[int] = mapped_column(ForeignKey("api_keys.id"))
    cell_id: Mapped[str | None] = mapped_column(String(100), default=None)
    # "<key id>:<cell id>:<client request id>", unique so a retried request finds its answer.
    idempotency_key: Mapped[str | None] = mapped_column(String(400), unique=True, default=None)
    photo_sha256: Mapped[str] = mapped_column(ForeignKey("photos.sha256"))
    instruction: Mapped[str] = mapped_column(Text)
    model_version: Mapped[str] = mapped_column(ForeignKey("model_versions.version"))
    parameters: Mapped[dict[str, Any]] = mapped_column(JSON)
    review_recommended: Mapped[bool] = mapped_column(Boolean)
    # How far below its review thresholds the answer fell (0 when not flagged); see
    # scanhd.recommender.Recommendation.uncertainty.
    review_uncertainty: Mapped[float] = mapped_column(Float, default=0.0, server_default="0")
    # Decided by the live review budget (flywheel.review.live); NULL when not flagged.
    review_triage: Mapped[Triage | None] = mapped_column(Vocabulary(Triage, 20), default=None)
    latency_ms: Mapped[float] = mapped_column(Float)

    feedback: Mapped[list[Feedback]] = relationship(
        back_populates="recommendation", order_by="Feedback.created_at"
    )


class Feedback(Base):
    """What a cell used after a recommendation and how the scan came out."""

    __tablename__ = "feedback"

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utc_now)
    recommendation_id: Mapped[str] = mapped_column(ForeignKey("recommendations.id"), index=True)
    api_key_id: Mapped[int] = mapped_column(ForeignKey("api_keys.id"))
    idempotency_key: Mapped[str | None] = mapped_column(String(400), unique=True, default=None)
    parameters_used: Mapped[dict[str, Any]] = mapped_column(JSON)
    outcome: Mapped[Outcome] = mapped_column(Vocabulary(Outcome, 20))
    note: Mapped[str | None] = mapped_column(Text, default=None)
    disagreements: Mapped[list[Any]] = mapped_column(JSON)
    sample_id: Mapped[str] = mapped_column(ForeignKey("samples.id"))

    recommendation: Mapped[RecommendationRecord] = relationship(back_populates="feedback")


class Sample(Base):
    """An instruction-observation-parameter triplet of the flywheel.

    A revision is a new sample whose ``revises`` names the sample it replaces; nothing is
    deleted, rejected samples stay.
    """

    __tablename__ = "samples"

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utc_now)
    instruction: Mapped[str] = mapped_column(Text)
    photo_sha256: Mapped[str] = mapped_column(ForeignKey("photos.sha256"), index=True)
    parameters: Mapped[dict[str, Any]] = mapped_column(JSON)
    slots: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    provenance: Mapped[Provenance] = mapped_column(Vocabulary(Provenance, 20))
    key: Mapped[str | None] = mapped_column(String(200), index=True, default=None)
    status: Mapped[SampleStatus] = mapped_column(Vocabulary(SampleStatus, 20), index=True)
    revises: Mapped[str | None] = mapped_column(ForeignKey("samples.id"), default=None)
    image_embedding: Mapped[bytes | None] = mapped_column(LargeBinary, default=None)
    object_id: Mapped[str | None] = mapped_column(String(100), default=None)
    # Manifest attributes beyond the triplet: category, surface, position, rotation, lighting.
    attributes: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    split: Mapped[Split] = mapped_column(
        Vocabulary(Split, 10), default=Split.TRAIN, server_default=Split.TRAIN.value
    )
    checks: Mapped[list[Any] | None] = mapped_column(JSON, default=None)


class SampleEvent(Base):
    """Audit trail: every change of a sample's status or content."""

    __tablename__ = "sample_events"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    sample_id: Mapped[str] = mapped_column(ForeignKey("samples.id"), index=True)
    at: Mapped[datetime] = mapped_column(UTCDateTime, default=utc_now)
    actor: Mapped[str] = mapped_column(String(100))
    action: Mapped[str] = mapped_column(String(40))
    changes: Mapped[dict[str, Any]] = mapped_column(JSON)
    reason: Mapped[str | None] = mapped_column(Text, default=None)


class ReviewItem(Base):
    """A sample waiting for an expert, with why it is here and who holds it."""

    __tablename__ = "review_items"

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utc_now)
    # A live recommendation flagged for review has no sample until a reviewer labels it.
    sample_id: Mapped[str | None] = mapped_column(ForeignKey("samples.id"), index=True)
    recommendation_id: Mapped[str | None] = mapped_column(
        ForeignKey("recommendations.id"), default=None, index=True
    )
    # The views of one key are reviewed together: the sample's key, else the item's own id.
    group_key: Mapped[str] = mapped_column(String(200), index=True)
    source: Mapped[ReviewSource] = mapped_column(Vocabulary(ReviewSource, 20))
    priority: Mapped[int] = mapped_column(Integer, index=True)
    uncertainty: Mapped[float] = mapped_column(Float)
    reasons: Mapped[list[Any]] = mapped_column(JSON)
    suggestion: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    round: Mapped[int] = mapped_column(Integer, default=0)
    status: Mapped[ReviewStatus] = mapped_column(Vocabulary(ReviewStatus, 20), index=True)
    claimed_by: Mapped[str | None] = mapped_column(String(100), default=None)
    lease_expires_at: Mapped[datetime | None] = mapped_column(UTCDateTime, default=None)
    closed_at: Mapped[datetime | None] = mapped_column(UTCDateTime, default=None)


class Verdict(Base):
    """A reviewer's decision on an item, with the structured feedback behind it."""

    __tablename__ = "verdicts"

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utc_now)
    item_id: Mapped[str] = mapped_column(ForeignKey("review_items.id"), index=True)
    sample_id: Mapped[str | None] = mapped_column(ForeignKey("samples.id"))
    reviewer: Mapped[str] = mapped_column(String(100))
    decision: Mapped[Decision] = mapped_column(Vocabulary(Decision, 20))
    parameters: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    instruction: Mapped[str | None] = mapped_column(Text, default=None)
    feedback: Mapped[list[Any]] = mapped_column(JSON)
    revision_id: Mapped[str | None] = mapped_column(ForeignKey("samples.id"), default=None)


class Contribution(Base):
    """A sample learned into (or unlearned from) a model version.

    ``weights`` are the ``P`` update weights ``partial_fit`` recorded, which unlearning
    subtracts again; ``None`` marks a sample learned inside a full fit, which only a full
    retrain can take out.
    """

    __tablename__ = "contributions"

    sample_id: Mapped[str] = mapped_column(ForeignKey("samples.id"), primary_key=True)
    model_version: Mapped[str] = mapped_column(
        ForeignKey("model_versions.version"), primary_key=True
    )
    action: Mapped[ContributionAction] = mapped_column(Vocabulary(ContributionAction, 10))
    weights: Mapped[list[Any] | None] = mapped_column(JSON, default=None)


PENDING_RETRAIN = "status IN ({})".format(", ".join(f"'{s}'" for s in PENDING_RETRAIN_STATUSES))


class RetrainJob(Base):
    """One retraining run: incremental or full, its candidate and whether it was promoted.

    A job is ``queued`` until ``scanhd worker`` claims it, then ``running``; at most one job is
    either (a unique index on a constant over those rows), so two replicas enqueueing at once
    cannot both succeed."""

    __tablename__ = "retrain_jobs"
    __table_args__ = (
        Index(
            "ix_retrain_jobs_one_pending",
            text("(1)"),
            unique=True,
            sqlite_where=text(PENDING_RETRAIN),
            postgresql_where=text(PENDING_RETRAIN),
        ),
    )

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    started_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utc_now)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime, default=None)
    kind: Mapped[RetrainKind] = mapped_column(Vocabulary(RetrainKind, 20))
    started_by: Mapped[str] = mapped_column(String(100))
    status: Mapped[RetrainStatus] = mapped_column(Vocabulary(RetrainStatus, 20), index=True)
    parent_version: Mapped[str | None] = mapped_column(String(64), default=None)
    candidate_version: Mapped[str | None] = mapped_column(String(64), default=None)
    promoted: Mapped[bool] = mapped_column(Boolean, default=False)
    report: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    # The abandoned job (its worker died) that this one runs again.
    retries: Mapped[str | None] = mapped_column(String(32), default=None)


class CheckReference(Base):
    """A fitted consistency reference of the canonical samples (a pickled
    :class:`~flywheel.checks.ConsistencyChecker`): ``scanhd worker`` fits and writes it, every
    web worker loads the newest one and checks new samples against it without fitting."""

    __tablename__ = "check_references"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    fitted_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utc_now)
    samples: Mapped[int] = mapped_column(Integer)
    # The newest sample status event the fit saw; a newer one means the canonical set changed.
    through_event: Mapped[int] = mapped_column(Integer)
    sha256: Mapped[str] = mapped_column(String(64))
    data: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)


class Lease(Base):
    """A named lock with an expiry, shared by every replica through the database."""

    __tablename__ = "leases"

    name: Mapped[str] = mapped_column(String(50), primary_key=True)
    holder: Mapped[str | None] = mapped_column(String(100), default=None)
    expires_at: Mapped[datetime | None] = mapped_column(UTCDateTime, default=None)


class ServiceSecret(Base):
    """A random secret generated once and shared by every replica (the photo links' key)."""

    __tablename__ = "service_secrets"

    name: Mapped[str] = mapped_column(String(50), primary_key=True)
    value: Mapped[bytes] = mapped_column(LargeBinary)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utc_now)
