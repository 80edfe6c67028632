"""Database rows -> public response bodies."""

from __future__ import annotations

from app.schemas import (
    CheckResultPublic,
    FeedbackPublic,
    ModelVersionPublic,
    ParameterChoicePublic,
    RecommendationDetail,
    RecommendationPublic,
    RetrainJobPublic,
    ReviewItemPublic,
    SampleDetail,
    SampleEventPublic,
    SamplePublic,
    VerdictPublic,
)
from flywheel.review.margins import item_margin
from flywheel.review.verdicts import VerdictOutcome
from flywheel.store.models import (
    Feedback,
    ModelVersion,
    RecommendationRecord,
    RetrainJob,
    ReviewItem,
    Sample,
    SampleEvent,
)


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


def sample_public(row: Sample) -> SamplePublic:
    return SamplePublic(
        id=row.id,
        created_at=row.created_at,
        instruction=row.instruction,
        photo_sha256=row.photo_sha256,
        parameters=row.parameters,
        slots=row.slots,
        provenance=row.provenance,
        key=row.key,
        object_id=row.object_id,
        attributes=row.attributes,
        split=row.split,
        status=row.status,
        revises=row.revises,
        checks=[CheckResultPublic.model_validate(result) for result in row.checks or []]
        if row.checks is not None
        else None,
    )


def sample_detail(row: Sample, events: list[SampleEvent]) -> SampleDetail:
    return SampleDetail(
        **sample_public(row).model_dump(),
        history=[
            SampleEventPublic(
                at=event.at,
                actor=event.actor,
                action=event.action,
                changes=event.changes,
                reason=event.reason,
            )
            for event in events
        ],
    )


def review_item_public(
    item: ReviewItem, sample: Sample | None, recommendation: RecommendationRecord | None
) -> ReviewItemPublic:
    closest = item_margin(sample, recommendation)
    return ReviewItemPublic(
        id=item.id,
        created_at=item.created_at,
        source=item.source,
        priority=item.priority,
        uncertainty=item.uncertainty,
        margin=closest.margin if closest is not None else None,
        margin_parameter=closest.parameter if closest is not None else None,
        reasons=item.reasons,
        suggestion=item.suggestion,
        round=item.round,
        status=item.status,
        claimed_by=item.claimed_by,
        lease_expires_at=item.lease_expires_at,
        sample=sample_public(sample) if sample is not None else None,
        recommendation=recommendation_public(recommendation) if recommendation else None,
    )


def verdict_public(outcome: VerdictOutcome) -> VerdictPublic:
    verdict = outcome.verdict
    return VerdictPublic(
        verdict_id=verdict.id,
        item_id=verdict.item_id,
        decision=verdict.decision,
        sample=sample_public(outcome.sample) if outcome.sample is not None else None,
        requeued_item_id=outcome.requeued.id if outcome.requeued is not None else None,
    )


def retrain_job_public(job: RetrainJob) -> RetrainJobPublic:
    return RetrainJobPublic(
        id=job.id,
        kind=job.kind,
        status=job.status,
        started_at=job.started_at,
        finished_at=job.finished_at,
        started_by=job.started_by,
        parent_version=job.parent_version,
        candidate_version=job.candidate_version,
        promoted=job.promoted,
        report=job.report,
        retries=job.retries,
    )
