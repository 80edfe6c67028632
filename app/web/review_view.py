"""What the review page shows of an item, and how its forms map back onto a verdict."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session

from flywheel.checks.margins import ParameterMargin
from flywheel.review.groups import ReviewGroup
from flywheel.review.margins import item_margin
from flywheel.review.verdicts import FeedbackNote, VerdictInput, ViewVerdict, recommended_levels
from flywheel.store.keys import Caller
from flywheel.store.models import utc_now
from flywheel.store.review_items import ItemRows, items_rows
from flywheel.store.vocabulary import Decision, FeedbackCriterion, ReviewStatus
from scanhd.profile import Level, ParameterSpec, SensorProfile

PARAMETER_FIELD = "parameter."
"""Form fields of the revise form are ``parameter.<name>``, one select per parameter."""

VIEW_FIELD = "view."
"""Form fields of a key's verdict are ``view.<item id>``: that view's own decision, if any."""


@dataclass(frozen=True)
class ParameterView:
    spec: ParameterSpec
    current: str
    proposed: str
    """The level the revise form starts on: the refiner's suggestion, else the current one."""
    scores: dict[str, float] | None
    margin: float | None


@dataclass(frozen=True)
class ItemView:
    rows: ItemRows
    parameters: list[ParameterView]
    suggestion: dict[str, Any] | None
    proposed_instruction: str
    """What the revise form's instruction starts with: the suggested one, else the current."""
    held_by_caller: bool
    closest: ParameterMargin | None
    """The model's smallest parameter margin on the item, with its parameter."""


def current_parameters(rows: ItemRows) -> dict[str, Any]:
    """The parameters under review: the sample's, or what the live recommendation advised."""
    if rows.sample is not None:
        return dict(rows.sample.parameters)
    assert rows.recommendation is not None
    return recommended_levels(rows.recommendation)


def item_view(rows: ItemRows, profile: SensorProfile, caller: Caller) -> ItemView:
    current = current_parameters(rows)
    suggestion = rows.item.suggestion or None
    suggested = (suggestion or {}).get("parameters") or {}
    choices = rows.recommendation.parameters if rows.recommendation is not None else {}
    parameters = [
        ParameterView(
            spec=spec,
            current=str(current.get(spec.name, "")),
            proposed=str(suggested.get(spec.name, current.get(spec.name, ""))),
            scores=choices[spec.name]["scores"] if spec.name in choices else None,
            margin=choices[spec.name]["margin"] if spec.name in choices else None,
        )
        for spec in profile.parameters
    ]
    item = rows.item
    held = (
        item.status == ReviewStatus.CLAIMED
        and item.claimed_by == caller.name
        and (item.lease_expires_at is None or item.lease_expires_at > utc_now())
    )
    instruction = (suggestion or {}).get("instruction") or rows.subject.instruction
    closest = item_margin(rows.sample, rows.recommendation)
    return ItemView(rows, parameters, suggestion, instruction, held, closest)


@dataclass(frozen=True)
class GroupView:
    """A key's undecided views, each as the item page shows it."""

    group: ReviewGroup
    views: list[ItemView]

    @property
    def held_by_caller(self) -> bool:
        return all(view.held_by_caller for view in self.views)


def group_view(
    session: Session, group: ReviewGroup, profile: SensorProfile, caller: Caller
) -> GroupView:
    views = [item_view(rows, profile, caller) for rows in items_rows(session, group.items)]
    return GroupView(group, views)


def group_verdict_from_form(
    form: Mapping[str, str], view: GroupView, profile: SensorProfile
) -> tuple[VerdictInput, list[ViewVerdict]]:
    """The key's verdict (a revision against its first view's label) and the views whose
    ``view.<item id>`` field asks for another decision, with the same feedback."""
    verdict = verdict_from_form(form, view.views[0].rows, profile)
    exceptions = [
        ViewVerdict(name.removeprefix(VIEW_FIELD), VerdictInput(value, feedback=verdict.feedback))
        for name, value in form.items()
        if name.startswith(VIEW_FIELD) and value
    ]
    return verdict, exceptions


def verdict_from_form(
    form: Mapping[str, str], rows: ItemRows, profile: SensorProfile
) -> VerdictInput:
    """A verdict from the page's forms; a revision carries only what the reviewer changed.

    Levels are matched exactly; anything else is passed on for the domain to refuse by name.
    """
    decision = form.get("decision", "")
    note = form.get("note", "").strip()
    feedback = (FeedbackNote(form.get("criterion", FeedbackCriterion.OTHER), note),) if note else ()
    if decision != Decision.REVISE:
        return VerdictInput(decision=decision, feedback=feedback)
    current = current_parameters(rows)
    chosen = {
        spec.name: _level(spec, form[PARAMETER_FIELD + spec.name])
        for spec in profile.parameters
        if PARAMETER_FIELD + spec.name in form
    }
    parameters = {**current, **chosen}
    instruction = form.get("instruction", rows.subject.instruction).strip()
    return VerdictInput(
        decision=decision,
        parameters=parameters if parameters != current else None,
        instruction=instruction if instruction != rows.subject.instruction else None,
        feedback=feedback,
    )


def _level(spec: ParameterSpec, text: str) -> Level | str:
    return next((level for level in spec.levels if str(level) == text), text)
