"""Check (i), instruction consistency: the slots the instruction expresses must be ``s``."""

from __future__ import annotations

from collections.abc import Mapping

from flywheel.checks.parser import ParsedInstruction, Unreadable
from flywheel.checks.results import CheckResult, Criterion
from flywheel.knowledge import Slots

NAME = Criterion.INSTRUCTION


def describe(slots: Slots) -> str:
    """Slots in words: ``local_detail (fine, local) on 'solder joints'``."""
    return f"{slots.task.value} ({slots.detail.value}, {slots.coverage.value}) on '{slots.target}'"


def check_instruction(
    parsed: ParsedInstruction | Unreadable, slots: Mapping[str, object] | None
) -> CheckResult:
    """Compare the parsed instruction with the labelled slots (raw, as the triplet has them)."""
    if isinstance(parsed, Unreadable):
        return CheckResult.fail(
            NAME, "instruction cannot be read", f"cannot read the instruction: it {parsed.reason}"
        )
    if slots is None:
        return CheckResult.skip(
            NAME, "no slots given", f"no slots to compare; it reads as {describe(parsed.slots)}"
        )
    try:
        labelled = Slots.from_dict(slots)
    except ValueError as exc:
        return CheckResult.fail(
            NAME, "slots are not an intent", f"the slots are not an intent of this world: {exc}"
        )
    read = parsed.slots
    differences: dict[str, str] = {}
    if read.detail is not labelled.detail:
        differences["detail"] = (
            f"instruction asks for '{read.detail.value}' detail "
            f"but slots say '{labelled.detail.value}'"
        )
    if read.coverage is not labelled.coverage:
        differences["coverage"] = (
            f"instruction asks for a {read.coverage.value} scan "
            f"but slots say '{labelled.coverage.value}'"
        )
    if read.target.casefold() != labelled.target.strip().casefold():
        differences["target"] = (
            f"instruction names '{read.target}' but slots say '{labelled.target}'"
        )
    if not differences:
        return CheckResult.ok(NAME, f"the instruction expresses the slots: {describe(read)}")
    reason = "; ".join(differences.values())
    if read.task is not labelled.task:
        reason += f" (so the task reads as '{read.task.value}', not '{labelled.task.value}')"
    return CheckResult.fail(NAME, "slots differ: " + ", ".join(differences), reason)
