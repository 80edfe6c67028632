"""A Label Studio JSON export turned back into verdicts on the review queue.

Each task's latest annotation that was not cancelled or skipped is read (tasks without one are
skipped): the decision is ``reject`` when chosen, otherwise ``revise`` when the parameter
choices or the corrected instruction differ from what the item shows and ``accept`` when they
do not. Every task is read and checked before any verdict is applied (:func:`plan_import`,
which needs no consistency checks, so a bad file is refused at once), and the verdicts are
applied in the caller's transaction, so an error in any task (naming it) imports nothing once
the caller rolls back, as :func:`flywheel.store.database.transaction` does. The tasks of one
file must come from one export (``data.export_id``): two exports may show the same item as it
stood at different times.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy.orm import Session

from flywheel.errors import InvalidInputError
from flywheel.labelstudio.config import (
    CHOICES,
    CORRECTED_INSTRUCTION,
    CRITERION,
    DECISION,
    IMAGE,
    NOTE,
    controls,
)
from flywheel.labelstudio.items import subject_of
from flywheel.review import queue
from flywheel.review.verdicts import CheckSample, FeedbackNote, VerdictInput, decide
from flywheel.store import review_items
from flywheel.store.vocabulary import Decision, FeedbackCriterion
from scanhd.errors import ScanHDError
from scanhd.profile import Level, ParameterSpec, SensorProfile

REVIEWER_PREFIX = "labelstudio:"
MAX_REVIEWER_LENGTH = 100


class AnnotationFileError(InvalidInputError):
    """A Label Studio file, or one task in it, that cannot be imported."""


@dataclass(frozen=True)
class Annotated:
    """One task's latest annotation, read and checked against the config and the profile."""

    task: str
    """How errors name the task: its place in the file, Label Studio id and item id."""
    item_id: str
    reviewer: str
    choices: dict[str, Level]
    decision: str | None
    instruction: str | None
    feedback: tuple[FeedbackNote, ...]


@dataclass(frozen=True)
class ImportPlan:
    """Every annotated task with the verdict it means, checked against the store."""

    verdicts: list[tuple[Annotated, VerdictInput]]
    skipped: int

    @property
    def revisions(self) -> int:
        """Verdicts that go through the consistency checks (which need a fitted reference)."""
        return sum(verdict.decision == Decision.REVISE for _, verdict in self.verdicts)


@dataclass(frozen=True)
class ImportSummary:
    decisions: Counter[str]
    requeued: int
    """Revisions that still fail a check and went back to the queue."""
    skipped: int
    """Tasks without an annotation to import."""


def import_annotations(
    session: Session,
    text: str,
    *,
    profile: SensorProfile,
    check_sample: CheckSample,
    round_limit: int,
    lease: timedelta,
    reviewer: str | None = None,
) -> ImportSummary:
    """Apply the annotations in ``text`` (a Label Studio JSON export) as verdicts.

    ``reviewer`` replaces ``labelstudio:<annotator email or id>`` as who decided.
    """
    plan = plan_import(session, text, profile=profile, reviewer=reviewer)
    return apply_import(
        session,
        plan,
        profile=profile,
        check_sample=check_sample,
        round_limit=round_limit,
        lease=lease,
    )


def plan_import(
    session: Session, text: str, *, profile: SensorProfile, reviewer: str | None = None
) -> ImportPlan:
    """Read and check the whole file against the store, changing nothing."""
    annotated, skipped = read_export(text, profile, reviewer)
    return ImportPlan([(entry, _verdict(session, entry, profile)) for entry in annotated], skipped)


def apply_import(
    session: Session,
    plan: ImportPlan,
    *,
    profile: SensorProfile,
    check_sample: CheckSample,
    round_limit: int,
    lease: timedelta,
) -> ImportSummary:
    """Apply a plan's verdicts in ``session``'s transaction."""
    decisions: Counter[str] = Counter()
    requeued = 0
    for entry, verdict in plan.verdicts:
        try:
            queue.claim(session, entry.item_id, entry.reviewer, lease)
            outcome = decide(
                session,
                entry.item_id,
                entry.reviewer,
                verdict,
                profile=profile,
                check_sample=check_sample,
                round_limit=round_limit,
            )
        except ScanHDError as exc:
            raise AnnotationFileError(f"{entry.task}: {exc}") from exc
        decisions[verdict.decision] += 1
        requeued += outcome.requeued is not None
    return ImportSummary(decisions, requeued, plan.skipped)


def read_export(
    text: str, profile: SensorProfile, reviewer: str | None = None
) -> tuple[list[Annotated], int]:
    """Every task's annotation, checked; and how many tasks had none."""
    try:
        tasks = json.loads(text)
    except json.JSONDecodeError as exc:
        where = _task_at(text, exc.pos)
        raise AnnotationFileError(
            f"{where}: not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})"
        ) from exc
    if not isinstance(tasks, list):
        raise AnnotationFileError("the file is not a Label Studio JSON export (a list of tasks)")
    kinds = controls(profile)
    annotated, items = [], set()
    exports: dict[str, str] = {}
    """Each export id in the file, with the first task that carries it."""
    for position, task in enumerate(tasks, start=1):
        _one_export(task, position, exports)
        entry = _read_task(task, position, profile, kinds, reviewer)
        if entry is None:
            continue
        if entry.item_id in items:
            raise AnnotationFileError(f"{entry.task}: a second task for the same review item")
        items.add(entry.item_id)
        annotated.append(entry)
    return annotated, len(tasks) - len(annotated)


def _one_export(task: object, position: int, exports: dict[str, str]) -> None:
    if not isinstance(task, dict):
        return  # reported by _read_task
    data = task.get("data")
    export_id = data.get("export_id") if isinstance(data, dict) else None
    if not isinstance(export_id, str) or not export_id:
        raise AnnotationFileError(
            f"task #{position}: data.export_id is missing; "
            "import only tasks written by `scanhd labelstudio export`"
        )
    exports.setdefault(export_id, f"task #{position}")
    if len(exports) > 1:
        (first, first_task), (second, second_task) = exports.items()
        raise AnnotationFileError(
            f"the file mixes two ScanHD exports, {first} (from {first_task}) and {second} "
            f"(from {second_task}); import each export's tasks from a file of its own"
        )


def _task_at(text: str, position: int) -> str:
    """Which task of a list holds ``position``: every task before it is complete JSON."""
    decoder = json.JSONDecoder()
    cursor, number = text.find("[") + 1, 1
    if cursor == 0 or position < cursor:
        return "the file"
    while True:
        while cursor < len(text) and text[cursor] in " \t\r\n,":
            cursor += 1
        try:
            _, end = decoder.raw_decode(text, cursor)
        except json.JSONDecodeError:
            return f"task #{number}"
        if end > position:
            return f"task #{number}"
        cursor, number = end, number + 1


def _read_task(
    task: object,
    position: int,
    profile: SensorProfile,
    kinds: Mapping[str, str],
    reviewer: str | None,
) -> Annotated | None:
    name = f"task #{position}"
    if not isinstance(task, dict):
        raise AnnotationFileError(f"{name}: not a JSON object")
    if "id" in task:
        name += f" (Label Studio id {task['id']})"
    data = task.get("data")
    item_id = data.get("item_id") if isinstance(data, dict) else None
    if not isinstance(item_id, str) or not item_id:
        raise AnnotationFileError(
            f"{name}: data.item_id is missing; "
            "import only tasks written by `scanhd labelstudio export`"
        )
    name += f", item {item_id}"
    annotations = task.get("annotations", [])
    if not isinstance(annotations, list) or not all(isinstance(a, dict) for a in annotations):
        raise AnnotationFileError(f"{name}: 'annotations' must be a list of objects")
    kept = [a for a in annotations if not (a.get("was_cancelled") or a.get("skipped"))]
    if not kept:
        return None
    latest = max(kept, key=lambda annotation: _created(annotation, name))
    values = _results(latest.get("result"), kinds, name)
    choices = {
        spec.name: _level(spec, values[spec.name], name)
        for spec in profile.parameters
        if spec.name in values
    }
    decision = _one_of(values.get(DECISION), tuple(Decision), "decision", name)
    criterion = _one_of(values.get(CRITERION), tuple(FeedbackCriterion), "criterion", name)
    note = values.get(NOTE)
    feedback = (
        (FeedbackNote(criterion or FeedbackCriterion.OTHER, note or ""),)
        if criterion or note
        else ()
    )
    return Annotated(
        task=name,
        item_id=item_id,
        reviewer=reviewer or _annotator(latest, name),
        choices=choices,
        decision=decision,
        instruction=values.get(CORRECTED_INSTRUCTION) or None,
        feedback=feedback,
    )


def _created(annotation: Mapping[str, Any], task: str) -> datetime:
    stamp = annotation.get("created_at")
    if stamp is None:
        return datetime.min.replace(tzinfo=UTC)
    try:
        created = datetime.fromisoformat(str(stamp))
    except ValueError as exc:
        raise AnnotationFileError(f"{task}: created_at {stamp!r} is not a timestamp") from exc
    return created if created.tzinfo else created.replace(tzinfo=UTC)


def _results(result: object, kinds: Mapping[str, str], task: str) -> dict[str, str]:
    """Each control's answer: the one choice, or the text, as a string."""
    if not isinstance(result, list):
        raise AnnotationFileError(f"{task}: the annotation's 'result' must be a list")
    values: dict[str, str] = {}
    for index, region in enumerate(result):
        where = f"{task}: result {index}"
        if not isinstance(region, dict):
            raise AnnotationFileError(f"{where}: not a JSON object")
        control = region.get("from_name")
        if not isinstance(control, str) or control not in kinds:
            raise AnnotationFileError(
                f"{where}: from_name {control!r} is not a control of the ScanHD labelling config"
            )
        kind = kinds[control]
        if region.get("type") != kind or region.get("to_name") != IMAGE:
            raise AnnotationFileError(
                f"{where} ({control}): expected type '{kind}' on '{IMAGE}', "
                f"got type {region.get('type')!r} on {region.get('to_name')!r}"
            )
        if control in values:
            raise AnnotationFileError(f"{where}: a second answer for '{control}'")
        values[control] = _answer(region.get("value"), kind, f"{where} ({control})")
    return values


def _answer(value: object, kind: str, where: str) -> str:
    key = "choices" if kind == CHOICES else "text"
    answer = value.get(key) if isinstance(value, dict) else None
    if not isinstance(answer, list) or not all(isinstance(part, str) for part in answer):
        raise AnnotationFileError(f"{where}: value.{key} must be a list of strings")
    if kind == CHOICES and len(answer) != 1:
        raise AnnotationFileError(f"{where}: exactly one choice expected, got {answer}")
    return "\n".join(part.strip() for part in answer).strip()


def _level(spec: ParameterSpec, choice: str, task: str) -> Level:
    for level in spec.levels:
        if str(level) == choice:
            return level
    raise AnnotationFileError(
        f"{task}: parameter {spec.name}: {choice!r} is not a level of the sensor profile "
        f"(allowed: {', '.join(spec.keys)})"
    )


def _one_of(choice: str | None, allowed: tuple[str, ...], what: str, task: str) -> str | None:
    if choice is not None and choice not in allowed:
        raise AnnotationFileError(f"{task}: {what} {choice!r} is not one of {', '.join(allowed)}")
    return choice


def _annotator(annotation: Mapping[str, Any], task: str) -> str:
    """``labelstudio:<email or id>`` of whoever completed the annotation.

    Label Studio exports ``completed_by`` as the user's id, or as the user with the email when
    the export expands it; ``created_username`` (``"<first> <last> <email>, <id>"``) carries the
    email either way.
    """
    author = annotation.get("completed_by")
    if isinstance(author, dict):
        author = author.get("email") or author.get("id")
    if not isinstance(author, str) or "@" not in author:
        author = _email_of(annotation.get("created_username"), author) or author
    if isinstance(author, bool) or not isinstance(author, int | str) or author == "":
        raise AnnotationFileError(
            f"{task}: the annotation does not say who completed it; pass --reviewer"
        )
    name = f"{REVIEWER_PREFIX}{author}"
    if len(name) > MAX_REVIEWER_LENGTH:
        raise AnnotationFileError(f"{task}: annotator name longer than {MAX_REVIEWER_LENGTH}")
    return name


def _email_of(username: object, user_id: object) -> str | None:
    """The email in Label Studio's ``created_username`` when it names user ``user_id``."""
    if not isinstance(username, str) or "," not in username:
        return None
    names, _, named_id = username.rpartition(",")
    email = names.split()[-1] if names.split() else ""
    if "@" not in email or named_id.strip() != str(user_id):
        return None
    return email


def _verdict(session: Session, entry: Annotated, profile: SensorProfile) -> VerdictInput:
    """The verdict the annotation means for the item as it stands."""
    try:
        subject = subject_of(session, review_items.get_item(session, entry.item_id))
    except ScanHDError as exc:
        raise AnnotationFileError(f"{entry.task}: {exc}") from exc
    if entry.decision == Decision.REJECT:
        return VerdictInput(Decision.REJECT, feedback=entry.feedback)
    missing = [name for name in profile.names if name not in entry.choices]
    if missing:
        raise AnnotationFileError(f"{entry.task}: no level chosen for {', '.join(missing)}")
    changed = sorted(
        name for name in profile.names if entry.choices[name] != subject.parameters.get(name)
    )
    instruction = entry.instruction if entry.instruction != subject.instruction else None
    decision = entry.decision or (Decision.REVISE if changed or instruction else Decision.ACCEPT)
    if decision == Decision.ACCEPT and (changed or instruction):
        what = ", ".join(changed + (["the instruction"] if instruction else []))
        raise AnnotationFileError(
            f"{entry.task}: decision 'accept' but {what} changed; choose revise or no decision"
        )
    if decision == Decision.REVISE and not (changed or instruction):
        raise AnnotationFileError(f"{entry.task}: decision 'revise' but nothing was corrected")
    if decision == Decision.ACCEPT:
        return VerdictInput(Decision.ACCEPT, feedback=entry.feedback)
    return VerdictInput(
        Decision.REVISE,
        parameters=dict(entry.choices) if changed else None,
        instruction=instruction,
        feedback=entry.feedback,
    )
