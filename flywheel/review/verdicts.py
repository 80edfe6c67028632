"""A reviewer's verdict: accept, revise or reject, with structured feedback (the paper's
``Delta_fb``), and what it does to the sample.

A revision goes back through the consistency checks; it becomes canonical when it passes and
returns to the queue (one round further) when it does not, until the round limit rejects it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session

from flywheel.errors import ConflictError, InvalidInputError
from flywheel.review import groups, queue
from flywheel.review.refiner import Refiner
from flywheel.review.routing import route_checked
from flywheel.store import records, review_items, samples
from flywheel.store.models import RecommendationRecord, ReviewItem, Sample, Verdict
from flywheel.store.vocabulary import Decision, FeedbackCriterion, Provenance, SampleStatus
from scanhd.profile import SensorProfile
from scanhd.validation import check_instruction

DEFAULT_ROUND_LIMIT = 3

CheckSample = Callable[[Session, Sample], list[dict[str, Any]]]
"""Runs the consistency checks on a stored sample; returns every check's result as JSON."""


@dataclass(frozen=True)
class FeedbackNote:
    criterion: str
    """A :class:`FeedbackCriterion` as given; :func:`decide` refuses any other by name."""
    note: str


@dataclass(frozen=True)
class VerdictInput:
    decision: str
    """A :class:`Decision` as given; :func:`decide` refuses any other by name."""
    parameters: dict[str, Any] | None = None
    instruction: str | None = None
    feedback: tuple[FeedbackNote, ...] = ()


@dataclass(frozen=True)
class VerdictOutcome:
    verdict: Verdict
    sample: Sample | None
    """The sample as it now stands: the accepted one, the revision, or the rejected one."""
    requeued: ReviewItem | None


def decide(
    session: Session,
    item_id: str,
    reviewer: str,
    verdict: VerdictInput,
    *,
    profile: SensorProfile,
    check_sample: CheckSample,
    round_limit: int = DEFAULT_ROUND_LIMIT,
    refiner: Refiner | None = None,
) -> VerdictOutcome:
    """Apply a verdict to an item the reviewer holds (else :class:`ConflictError`)."""
    _validate(verdict, profile)
    item = queue.settle(session, item_id, reviewer)
    return _apply(session, item, reviewer, verdict, check_sample, round_limit, refiner)


@dataclass(frozen=True)
class ViewVerdict:
    """A view of a group that gets another verdict (or label) than the rest of its group."""

    item_id: str
    verdict: VerdictInput


def decide_group(
    session: Session,
    key: str,
    reviewer: str,
    verdict: VerdictInput,
    *,
    exceptions: Sequence[ViewVerdict] = (),
    profile: SensorProfile,
    check_sample: CheckSample,
    round_limit: int = DEFAULT_ROUND_LIMIT,
    refiner: Refiner | None = None,
) -> list[VerdictOutcome]:
    """Apply one verdict to every view of ``key`` the reviewer holds, ``exceptions`` aside.

    Each view gets the verdict row and audit rows a single verdict would give it. An exception
    naming an item that is not a view of ``key`` is refused by name before anything changes.
    """
    _validate(verdict, profile)
    for index, exception in enumerate(exceptions):
        _validate(exception.verdict, profile, field=f"views[{index}]")
    differing = _differing_views(session, key, exceptions)
    items = groups.settle_group(session, key, reviewer)
    unheld = sorted(set(differing) - {item.id for item in items})
    if unheld:
        raise ConflictError(f"view {unheld[0]} of key {key} is not one you hold undecided")
    return [
        _apply(
            session,
            item,
            reviewer,
            differing.get(item.id, verdict),
            check_sample,
            round_limit,
            refiner,
        )
        for item in items
    ]


def _differing_views(
    session: Session, key: str, exceptions: Sequence[ViewVerdict]
) -> dict[str, VerdictInput]:
    """The exceptions by item id, each checked to be a view of ``key`` and named once."""
    keys = review_items.keys_of(session, [exception.item_id for exception in exceptions])
    differing: dict[str, VerdictInput] = {}
    for index, exception in enumerate(exceptions):
        field, item_id = f"views[{index}].item_id", exception.item_id
        if item_id not in keys:
            raise InvalidInputError(f"item {item_id} is no view of key {key}", field)
        if keys[item_id] != key:
            raise InvalidInputError(
                f"item {item_id} is a view of key {keys[item_id]}, not of key {key}", field
            )
        if item_id in differing:
            raise InvalidInputError(f"item {item_id} is named twice", field)
        differing[item_id] = exception.verdict
    return differing


def _apply(
    session: Session,
    item: ReviewItem,
    reviewer: str,
    verdict: VerdictInput,
    check_sample: CheckSample,
    round_limit: int,
    refiner: Refiner | None,
) -> VerdictOutcome:
    """What a verdict does to a settled item's sample, and its verdict row."""
    sample = _subject(session, item, verdict, reviewer)
    requeued = None
    note = "; ".join(f"{entry.criterion}: {entry.note}" for entry in verdict.feedback) or None
    reason = f"review {verdict.decision} by {reviewer}" + (f" ({note})" if note else "")
    revision_id = None
    if verdict.decision == Decision.ACCEPT:
        samples.set_status(session, sample, SampleStatus.CANONICAL, actor=reviewer, reason=reason)
    elif verdict.decision == Decision.REJECT:
        samples.set_status(session, sample, SampleStatus.REJECTED, actor=reviewer, reason=reason)
    else:
        sample = samples.revise(
            session,
            sample,
            parameters=verdict.parameters,
            instruction=verdict.instruction,
            actor=reviewer,
            reason=reason,
        )
        revision_id = sample.id
        requeued = recheck(
            session,
            sample,
            check_sample,
            actor=reviewer,
            round_=item.round + 1,
            round_limit=round_limit,
            refiner=refiner,
        )
    row = review_items.add_verdict(
        session,
        item_id=item.id,
        sample_id=item.sample_id or (sample.id if sample is not None else None),
        reviewer=reviewer,
        decision=Decision(verdict.decision),
        parameters=verdict.parameters,
        instruction=verdict.instruction,
        feedback=[{"criterion": e.criterion, "note": e.note} for e in verdict.feedback],
        revision_id=revision_id,
    )
    return VerdictOutcome(row, sample, requeued)


def recheck(
    session: Session,
    sample: Sample,
    check_sample: CheckSample,
    *,
    actor: str,
    round_: int,
    round_limit: int = DEFAULT_ROUND_LIMIT,
    refiner: Refiner | None = None,
) -> ReviewItem | None:
    """Run the checks on a revised sample: canonical if it passes, else back to the queue."""
    results = check_sample(session, sample)
    return route_checked(
        session,
        sample,
        results,
        actor=actor,
        round_=round_,
        round_limit=round_limit,
        refiner=refiner,
    )


def _subject(session: Session, item: ReviewItem, verdict: VerdictInput, reviewer: str) -> Sample:
    """The item's sample; a live recommendation gets one now, labelled as recommended."""
    if item.sample_id is not None:
        return samples.get_sample(session, item.sample_id)
    assert item.recommendation_id is not None  # an item is about a sample or a recommendation
    record = records.get_recommendation(session, item.recommendation_id)
    return samples.add_sample(
        session,
        samples.SampleInput(
            instruction=record.instruction,
            photo_sha256=record.photo_sha256,
            parameters=recommended_levels(record),
            provenance=Provenance.REVIEW,
        ),
        actor=reviewer,
        reason=f"review of recommendation {record.id}",
    )


def recommended_levels(record: RecommendationRecord) -> dict[str, Any]:
    """The level a stored recommendation chose for each parameter."""
    return {name: choice["value"] for name, choice in record.parameters.items()}


def _validate(verdict: VerdictInput, profile: SensorProfile, field: str | None = None) -> None:
    if verdict.decision not in set(Decision):
        raise InvalidInputError(f"decision must be one of {', '.join(Decision)}", field)
    for entry in verdict.feedback:
        if entry.criterion not in set(FeedbackCriterion):
            raise InvalidInputError(
                f"feedback criterion {entry.criterion!r} is not one of "
                + ", ".join(FeedbackCriterion),
                field,
            )
    if verdict.decision == Decision.REVISE:
        if verdict.parameters is None and verdict.instruction is None:
            raise InvalidInputError("a revision needs corrected parameters or instruction", field)
        if verdict.parameters is not None:
            profile.encode(verdict.parameters)  # names the offending field; nothing is snapped
        if verdict.instruction is not None:
            check_instruction(verdict.instruction)
    elif verdict.parameters is not None or verdict.instruction is not None:
        raise InvalidInputError(
            f"a verdict '{verdict.decision}' takes no corrections; use revise", field
        )
