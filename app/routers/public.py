"""Database rows -> public response bodies."""

from __future__ import annotations

from app.schemas import (
    FeedbackPublic,
    ModelVersionPublic,
    ParameterChoicePublic,
    RecommendationDetail,
    RecommendationPublic,
)
from flywheel.store.models import Feedback, ModelVersion, RecommendationRecord


def recommendation_public(row: RecommendationRecord) -> RecommendationPublic:
    return RecommendationPublic(
        recommendation_id=row.id,
        model_version=row.model_version,
        parameters={
            name: ParameterChoicePublic.model_validate(choice)
            for name, choice in row.parameters.items()
        },
        review_recommended=row.review_recommended,
        latency_ms=row.latency_ms,
    )


def recommendation_detail(row: RecommendationRecord) -> RecommendationDetail:
    return RecommendationDetail(
        **recommendation_public(row).model_dump(),
        created_at=row.created_at,
        cell_id=row.cell_id,
        instruction=row.instruction,
        photo_sha256=row.photo_sha256,
        feedback=[feedback_public(item) for item in row.feedback],
    )


def feedback_public(row: Feedback) -> FeedbackPublic:
    return FeedbackPublic(
        feedback_id=row.id,
        recommendation_id=row.recommendation_id,
        created_at=row.created_at,
        parameters_used=row.parameters_used,
        outcome=row.outcome,
        note=row.note,
        disagrees=bool(row.disagreements),
        disagreements=list(row.disagreements),
        sample_id=row.sample_id,
    )


def model_version_public(row: ModelVersion, active: str | None) -> ModelVersionPublic:
    return ModelVersionPublic(
        version=row.version,
        created_at=row.created_at,
        parent=row.parent,
        encoder_name=row.encoder_name,
        profile_name=row.profile_name,
        samples=row.samples,
        metrics=row.metrics,
        note=row.note,
        artifact_sha256=row.artifact_sha256,
        active=row.version == active,
    )
