"""Recommendations and feedback: what the service answered and what the cell did with it.

Feedback turns into a ``candidate`` triplet of the flywheel (instruction, stored photo, the
parameters actually used), with its audit row, in the same transaction.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from flywheel.errors import NotFoundError
from flywheel.store import samples
from flywheel.store.models import Feedback, RecommendationRecord
from flywheel.store.vocabulary import Outcome, Provenance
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
