"""Recommendations and feedback: what the service answered and what the cell did with it.

Feedback turns into a ``candidate`` triplet of the flywheel (instruction, stored photo, the
parameters actually used), with its audit row, in the same transaction. Flagged answers wait
``pending`` for the live review's triage (:mod:`flywheel.review.live`), read and marked here.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session, selectinload

from flywheel.errors import NotFoundError
from flywheel.store import samples
from flywheel.store.models import Feedback, RecommendationRecord, ReviewItem
from flywheel.store.vocabulary import Outcome, Provenance, ReviewSource, Triage
from scanhd.profile import SensorProfile


def idempotency_key(key_id: int, scope: str | None, client_id: str | None) -> str | None:
    """Retries are recognised per API key and cell; no client id means no deduplication."""
    if client_id is None:
        return None
    return f"{key_id}:{scope or ''}:{client_id}"


def find_recommendation_by_idempotency(
    session: Session, key: str | None
) -> RecommendationRecord | None:
    if key is None:
        return None
    return session.scalar(
        select(RecommendationRecord).where(RecommendationRecord.idempotency_key == key)
    )


def get_recommendation(
    session: Session, recommendation_id: str, *, of_key: int | None = None
) -> RecommendationRecord:
    """The recommendation, which must have been asked for by key ``of_key`` when one is given:
    another key's is not found, so a caller cannot tell that it exists."""
    query = select(RecommendationRecord).where(RecommendationRecord.id == recommendation_id)
    if of_key is not None:
        query = query.where(RecommendationRecord.api_key_id == of_key)
    row = session.scalar(query.options(selectinload(RecommendationRecord.feedback)))
    if row is None:
        raise NotFoundError("recommendation", recommendation_id)
    return row


@dataclass(frozen=True)
class FeedbackInput:
    recommendation_id: str
    parameters_used: Mapping[str, Any]
    outcome: Outcome
    note: str | None
    client_feedback_id: str | None


def add_recommendation(session: Session, record: RecommendationRecord) -> None:
    """Store an answer; one whose idempotency key another answer has already raises
    :class:`~sqlalchemy.exc.IntegrityError` when the transaction writes it (a retry raced in)."""
    session.add(record)


def record_feedback(
    session: Session,
    profile: SensorProfile,
    feedback: FeedbackInput,
    *,
    key_id: int,
    actor: str,
    of_key: int | None = None,
) -> tuple[Feedback, bool]:
    """Store feedback and its candidate triplet; returns the row and whether it is new.

    The parameters are checked against the sensor profile first (an out-of-profile value raises
    :class:`~scanhd.errors.InvalidConfigurationError` naming the field; nothing is snapped).
    A repeated ``client_feedback_id`` from the same key returns the first row. With ``of_key``
    only that key's recommendations take feedback (see :func:`get_recommendation`).
    """
    key = idempotency_key(key_id, None, feedback.client_feedback_id)
    if key is not None:
        existing = session.scalar(select(Feedback).where(Feedback.idempotency_key == key))
        if existing is not None:
            return existing, False
    recommendation = get_recommendation(session, feedback.recommendation_id, of_key=of_key)
    profile.encode(feedback.parameters_used)
    used = {spec.name: feedback.parameters_used[spec.name] for spec in profile.parameters}
    disagreements = [
        name for name, value in used.items() if recommendation.parameters[name]["value"] != value
    ]
    sample = samples.add_sample(
        session,
        samples.SampleInput(
            instruction=recommendation.instruction,
            photo_sha256=recommendation.photo_sha256,
            parameters=used,
            provenance=Provenance.FEEDBACK,
        ),
        actor=actor,
        reason=f"feedback on recommendation {recommendation.id}: outcome {feedback.outcome}",
    )
    row = Feedback(
        recommendation_id=recommendation.id,
        api_key_id=key_id,
        idempotency_key=key,
        parameters_used=used,
        outcome=feedback.outcome,
        note=feedback.note,
        disagreements=disagreements,
        sample_id=sample.id,
    )
    session.add(row)
    session.flush()
    return row, True


CHUNK = 500
"""Ids per ``IN`` list (SQLite's bound-parameter limit)."""


@dataclass(frozen=True)
class Flagged:
    """A flagged answer waiting for the live review's triage."""

    id: str
    cell_id: str | None
    photo_sha256: str
    instruction: str
    uncertainty: float
    created_at: datetime

    @property
    def pair(self) -> tuple[str, str]:
        return self.photo_sha256, self.instruction


def oldest_pending(
    session: Session, *, after: datetime | None, before: datetime
) -> datetime | None:
    """When the oldest answer still pending triage given before ``before`` (and at or after
    ``after``, when given) was given; ``None`` when there is none."""
    query = select(func.min(RecommendationRecord.created_at)).where(
        RecommendationRecord.review_triage == Triage.PENDING,
        RecommendationRecord.created_at < before,
    )
    if after is not None:
        query = query.where(RecommendationRecord.created_at >= after)
    return session.scalar(query)


def pending(session: Session, start: datetime, end: datetime) -> list[Flagged]:
    """The answers given from ``start`` until before ``end`` that are still pending triage."""
    record = RecommendationRecord
    rows = session.execute(
        select(
            record.id,
            record.cell_id,
            record.photo_sha256,
            record.instruction,
            record.review_uncertainty,
            record.created_at,
        ).where(
            record.review_triage == Triage.PENDING,
            record.created_at >= start,
            record.created_at < end,
        )
    ).all()
    return [Flagged(*row) for row in rows]


def queued_of_cell(session: Session, cell: str | None, start: datetime, end: datetime) -> int:
    """How many answers of ``cell`` (``None``: of no cell) given from ``start`` until before
    ``end`` the triage queued."""
    column = RecommendationRecord.cell_id
    return (
        session.scalar(
            select(func.count())
            .select_from(RecommendationRecord)
            .where(
                column.is_(None) if cell is None else column == cell,
                RecommendationRecord.review_triage == Triage.QUEUED,
                RecommendationRecord.created_at >= start,
                RecommendationRecord.created_at < end,
            )
        )
        or 0
    )


def pairs_with_live_items(session: Session, photos: set[str]) -> set[tuple[str, str]]:
    """The (photo, instruction) of every answer about one of ``photos`` with a live review item."""
    pairs: set[tuple[str, str]] = set()
    for chunk in _chunks(sorted(photos)):
        rows = session.execute(
            select(RecommendationRecord.photo_sha256, RecommendationRecord.instruction)
            .join(ReviewItem, ReviewItem.recommendation_id == RecommendationRecord.id)
            .where(
                ReviewItem.source == ReviewSource.LIVE, RecommendationRecord.photo_sha256.in_(chunk)
            )
        ).all()
        pairs.update((photo, instruction) for photo, instruction in rows)
    return pairs


def mark_triaged(session: Session, decisions: Mapping[str, Triage]) -> int:
    """Mark each answer with its decision if it is still pending triage (an UPDATE conditional
    on that per decision and chunk of ids); how many were marked."""
    by_decision: dict[Triage, list[str]] = defaultdict(list)
    for answer_id, decision in decisions.items():
        by_decision[decision].append(answer_id)
    changed = 0
    for decision, ids in by_decision.items():
        for chunk in _chunks(ids):
            result = session.execute(
                update(RecommendationRecord)
                .where(
                    RecommendationRecord.id.in_(chunk),
                    RecommendationRecord.review_triage == Triage.PENDING,
                )
                .values(review_triage=decision)
                .execution_options(synchronize_session=False)
            )
            changed += result.rowcount  # type: ignore[attr-defined]
    return changed


def _chunks(values: Sequence[str]) -> Iterator[Sequence[str]]:
    for offset in range(0, len(values), CHUNK):
        yield values[offset : offset + CHUNK]
