"""Request and response bodies of the HTTP API."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictFloat,
    StrictInt,
    StrictStr,
    WithJsonSchema,
    field_validator,
)
from pydantic_core import PydanticCustomError

from app.storable import ERROR_TYPE, REFUSAL, storable
from flywheel.store.vocabulary import (
    Decision,
    FeedbackCriterion,
    Outcome,
    Provenance,
    RetrainKind,
    RetrainStatus,
    ReviewSource,
    ReviewStatus,
    SampleStatus,
    Split,
)

LevelValue = StrictInt | StrictFloat | StrictStr

MAX_OFFSET = 2**31 - 1
"""Largest page offset a listing takes (beyond it the databases' integers overflow)."""

LETTER_PATTERN = r"[^\W\d_]"
"""Somewhere in the text, a letter (documented here; the core's instruction check enforces it)."""


PARAMETERS_PLACEHOLDER: dict[str, Any] = {"x-scanhd-profile": "ScannerParameters"}
"""Where the parameters' schema goes: the configured profile's, which the app puts in its
OpenAPI document (``app.openapi``), so that no model depends on a profile at import."""

ScannerParameters = Annotated[dict[str, LevelValue], WithJsonSchema(PARAMETERS_PLACEHOLDER)]
"""Every parameter of the configured sensor profile, each one of its levels (the profile
checks this and names the offending field)."""


STORABLE_PATTERN = r"^[^\u0000]*$"
"""Text without NUL, which the database cannot store (enforced by ``Strict``'s validator)."""


def _document_storable_text(schema: dict[str, Any]) -> None:
    """Say in every text property's schema what the validator enforces: no NUL."""
    for field in schema.get("properties", {}).values():
        for option in field.get("anyOf", [field]):
            if option.get("type") != "string" or "enum" in option:
                continue
            if "pattern" in option:  # one pattern per schema: the second goes in allOf
                option.setdefault("allOf", []).append({"pattern": STORABLE_PATTERN})
            else:
                option["pattern"] = STORABLE_PATTERN


class Strict(BaseModel):
    """Unknown fields are refused, never ignored, and so is text the database cannot store."""

    model_config = ConfigDict(extra="forbid", json_schema_extra=_document_storable_text)

    @field_validator("*")
    @classmethod
    def _refuse_unstorable_text(cls, value: Any) -> Any:
        if not _holds_storable_text(value):
            raise PydanticCustomError(ERROR_TYPE, REFUSAL)
        return value


def _holds_storable_text(value: Any) -> bool:
    """Whether a validated field's text, or the text in its dict or list, can be stored.

    Nested request models pass: their own validator has already named the inner field.
    """
    if isinstance(value, str):
        return storable(value)
    if isinstance(value, dict):
        return all(map(_holds_storable_text, [*value, *value.values()]))
    if isinstance(value, list):
        return all(map(_holds_storable_text, value))
    return True


class ErrorDetail(BaseModel):
    code: str = Field(examples=["invalid_parameters"])
    message: str = Field(examples=["exposure_time: 90 us is not a level of this sensor profile"])
    field: str | None = Field(None, examples=["exposure_time"])


class ErrorPublic(BaseModel):
    error: ErrorDetail


class ParameterChoicePublic(BaseModel):
    value: LevelValue = Field(description="The recommended level.")
    scores: dict[str, float] = Field(description="Cosine similarity of every level.")
    margin: float = Field(
        description=(
            "How much the configuration's summed score would lose with another level of this "
            "parameter."
        )
    )


class RecommendFields(Strict):
    """The text fields of ``/v1/recommend``, in the multipart form and in JSON alike."""

    instruction: str = Field(
        min_length=1,
        max_length=1000,
        description="1 to 1000 characters with at least one letter.",
        examples=["check the solder joints up close"],
        json_schema_extra={"pattern": LETTER_PATTERN},
    )
    cell_id: str | None = Field(None, min_length=1, max_length=100, examples=["cell-07"])
    client_request_id: str | None = Field(
        None,
        min_length=1,
        max_length=200,
        description="Retries with the same id are answered once.",
    )


class RecommendJSON(RecommendFields):
    """The JSON form of ``/v1/recommend``."""

    image_base64: str = Field(
        description="The photo's bytes (JPEG, PNG, BMP or TIFF), base64.",
        json_schema_extra={"contentEncoding": "base64"},
    )


class RecommendationPublic(BaseModel):
    recommendation_id: str
    model_version: str
    parameters: dict[str, ParameterChoicePublic]
    review_recommended: bool = Field(
        description="True when some parameter's margin is below its calibrated threshold."
    )
    latency_ms: float


class FeedbackCreate(Strict):
    recommendation_id: str = Field(min_length=1, max_length=32)
    parameters_used: ScannerParameters = Field(
        description="Every parameter as used on the scanner."
    )
    outcome: Outcome
    note: str | None = Field(None, max_length=2000)
    client_feedback_id: str | None = Field(None, min_length=1, max_length=200)


class FeedbackPublic(BaseModel):
    feedback_id: str
    recommendation_id: str
    created_at: datetime
    parameters_used: dict[str, LevelValue]
    outcome: Outcome
    note: str | None
    disagrees: bool = Field(description="Whether any parameter used differs from the advice.")
    disagreements: list[str]
    sample_id: str = Field(description="The candidate triplet this feedback became.")


class RecommendationDetail(RecommendationPublic):
    created_at: datetime
    cell_id: str | None
    instruction: str
    photo_sha256: str
    feedback: list[FeedbackPublic]


class ModelVersionPublic(BaseModel):
    version: str
    created_at: datetime
    parent: str | None
    encoder_name: str
    profile_name: str
    samples: int
    metrics: dict[str, Any]
    note: str | None
    artifact_sha256: str
    active: bool


class ModelsPublic(BaseModel):
    data: list[ModelVersionPublic]
    count: int


class Health(BaseModel):
    status: Literal["ok"]


class Readiness(BaseModel):
    status: Literal["ready"]
    model_version: str


class CheckResultPublic(BaseModel):
    name: str = Field(examples=["instruction"])
    passed: bool
    reason: str = Field(examples=["the instruction asks for coarse detail; the slots say fine"])
    score: float | None = None


class SamplePublic(BaseModel):
    id: str
    created_at: datetime
    instruction: str
    photo_sha256: str
    parameters: dict[str, LevelValue]
    slots: dict[str, Any] | None
    provenance: Provenance
    key: str | None
    object_id: str | None
    attributes: dict[str, Any] | None
    split: Split
    status: SampleStatus
    revises: str | None
    checks: list[CheckResultPublic] | None


class SampleEventPublic(BaseModel):
    at: datetime
    actor: str
    action: str
    changes: dict[str, Any]
    reason: str | None


class SampleDetail(SamplePublic):
    history: list[SampleEventPublic]


class SamplesPublic(BaseModel):
    data: list[SamplePublic]
    count: int


class ReviewItemPublic(BaseModel):
    id: str
    created_at: datetime
    source: ReviewSource = Field(description="check, live (a doubtful recommendation) or feedback.")
    priority: int
    uncertainty: float = Field(
        description="How strongly the item was flagged, which orders items of one priority: the"
        " highest score of its failing checks, a live answer's doubt, or the weight of a"
        " feedback outcome. The model's own doubt is `margin`."
    )
    margin: float | None = Field(
        description="The model's smallest parameter margin on the item (best level's similarity"
        " minus the second's; smaller is less sure), null without model scores."
    )
    margin_parameter: str | None = Field(description="The parameter of that margin.")
    reasons: list[dict[str, Any]] = Field(description="The failing checks or the trigger.")
    suggestion: dict[str, Any] | None = Field(description="The refiner's proposal, if any.")
    round: int
    status: ReviewStatus
    claimed_by: str | None
    lease_expires_at: datetime | None
    sample: SamplePublic | None
    recommendation: RecommendationPublic | None


class ReviewQueuePublic(BaseModel):
    data: list[ReviewItemPublic]
    count: int


class FeedbackNoteCreate(Strict):
    criterion: FeedbackCriterion
    note: str = Field(min_length=1, max_length=2000)


class VerdictCreate(Strict):
    decision: Decision
    parameters: ScannerParameters | None = Field(
        None, description="Corrected parameters (revise only)."
    )
    instruction: str | None = Field(
        None,
        min_length=1,
        max_length=1000,
        description="Corrected instruction (revise only).",
        json_schema_extra={"pattern": LETTER_PATTERN},
    )
    feedback: list[FeedbackNoteCreate] = Field(default_factory=list, max_length=20)


class VerdictPublic(BaseModel):
    verdict_id: str
    item_id: str
    decision: Decision
    sample: SamplePublic | None = Field(description="The sample as it now stands.")
    requeued_item_id: str | None = Field(
        description="A revision that still fails a check is queued again under this id."
    )


QueueSort = Literal["priority", "margin"]


class ReviewGroupPublic(BaseModel):
    key: str = Field(
        description="The samples' key, whose views are reviewed together; a live item's own id."
    )
    object_id: str | None
    cells: list[str] = Field(description="The cells its views came from (live and feedback).")
    sources: list[ReviewSource]
    criteria: list[str] = Field(description="The failing checks and triggers of its views.")
    priority: int
    margin: float | None = Field(
        description="The model's smallest parameter margin over all its views (smaller is less"
        " sure), null when no view has model scores."
    )
    margin_parameter: str | None = Field(description="The parameter of that margin.")
    claimed_by: str | None = Field(description="Who holds the group now, if anyone.")
    lease_expires_at: datetime | None
    views: list[ReviewItemPublic] = Field(description="Its undecided items, oldest first.")


class ReviewGroupsPublic(BaseModel):
    data: list[ReviewGroupPublic]
    count: int


class ViewVerdictCreate(VerdictCreate):
    item_id: str = Field(min_length=1, max_length=32, description="A view (item) of the group.")


class GroupVerdictCreate(VerdictCreate):
    """One verdict for every view of the group, but for the views named in ``views``."""

    views: list[ViewVerdictCreate] = Field(
        default_factory=list,
        max_length=500,
        description="Views that get another verdict or label than the rest of the group.",
    )


class GroupVerdictPublic(BaseModel):
    key: str
    verdicts: list[VerdictPublic] = Field(description="One per view the verdict decided.")


class BulkAcceptCreate(Strict):
    """The queue's filters: every claimable group they select is accepted (one is required)."""

    source: ReviewSource | None = None
    criterion: str | None = Field(None, min_length=1, max_length=50)
    object_id: str | None = Field(None, min_length=1, max_length=100)
    cell_id: str | None = Field(None, min_length=1, max_length=100)
    feedback: list[FeedbackNoteCreate] = Field(default_factory=list, max_length=20)


class BulkAcceptPublic(BaseModel):
    accepted: dict[str, int] = Field(description="Views accepted, by key.")
    skipped: dict[str, str] = Field(description="Why a selected key was left alone, by key.")


class RetrainCreate(Strict):
    kind: RetrainKind = RetrainKind.INCREMENTAL


class RetrainJobPublic(BaseModel):
    id: str
    kind: RetrainKind
    status: RetrainStatus = Field(
        description="queued (waiting for scanhd worker), running, promoted, rejected, skipped, "
        "failed or abandoned (its worker died; the report's ``abandoned`` says when and why, "
        "``retried_by`` which job runs it again)."
    )
    started_at: datetime = Field(description="When it was queued, then when a worker took it.")
    finished_at: datetime | None
    started_by: str
    parent_version: str | None
    candidate_version: str | None
    promoted: bool
    report: dict[str, Any]
    retries: str | None = Field(description="The abandoned job this one runs again, if any.")


class RetrainJobsPublic(BaseModel):
    data: list[RetrainJobPublic]
    count: int
