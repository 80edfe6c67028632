"""Check (vi), the scanning prior knowledge: the parameters follow the canonical rules.

The rules are those of the default world (:mod:`flywheel.knowledge.rules`), applied to the
slots the instruction expresses on the object the photo shows. The candidates are the objects
that have the target, the one the instruction names if it names one, otherwise those holding
at least ``min_share`` of the photo's belief; the parameters pass when they are canonical for
one of them, so an uncertain recognition between two objects never fails a correct label. When
the recogniser is not confident for the key (see :func:`~flywheel.checks.appearance.recognised`)
the candidates are every object of the reference that has the target: the parameters then fail
only when they are canonical for none of them, which no recognition could make right.
"""

from __future__ import annotations

from collections.abc import Mapping

from flywheel.checks.appearance import (
    NO_LABELS,
    NOT_RECOGNISED,
    Belief,
    describe_belief,
    not_recognised_reason,
    recognised,
)
from flywheel.checks.instruction import describe
from flywheel.checks.parser import ParsedInstruction, Unreadable
from flywheel.checks.results import CheckResult, Criterion
from flywheel.knowledge import OBJECTS_BY_ID, canonical_parameters, get_object

NAME = Criterion.KNOWLEDGE


def judges_by_object(parsed: ParsedInstruction, belief: Belief, min_confidence: float) -> bool:
    """Whether the rules are applied to one object: the one named, or one seen with confidence.

    Only then does a pass vouch for the label; otherwise it says only that some object with the
    target would be scanned so.
    """
    return parsed.object_id is not None or recognised(belief, min_confidence) is not None


def check_knowledge(
    parsed: ParsedInstruction | Unreadable,
    parameters: Mapping[str, object],
    belief: Belief,
    min_share: float,
    min_confidence: float,
) -> CheckResult:
    """Whether ``parameters`` are canonical for the parsed slots on the object seen."""
    if isinstance(parsed, Unreadable):
        return CheckResult.skip(
            NAME, "instruction unreadable", "the rules need the slots, and none could be read"
        )
    if not belief and parsed.object_id is None:
        return CheckResult.skip(NAME, "no object labels", NO_LABELS)
    slots = parsed.slots
    ranked = sorted(belief, key=lambda label: -belief[label])
    confident = judges_by_object(parsed, belief, min_confidence)
    if parsed.object_id is not None:
        plausible = [parsed.object_id]
    elif confident:
        plausible = [label for label in ranked if belief[label] >= min_share] or ranked[:1]
    else:
        unknown = sum(share for label, share in belief.items() if label not in OBJECTS_BY_ID)
        if unknown >= min_share:
            # It may be a plant's own object, which the rules do not describe.
            return CheckResult.skip(
                NAME, NOT_RECOGNISED, not_recognised_reason(belief, min_confidence)
            )
        plausible = ranked
    known = [label for label in plausible if label in OBJECTS_BY_ID]
    if not known:
        return CheckResult.skip(
            NAME,
            "object not in the knowledge base",
            f"the photo shows {describe_belief(belief)}, which the knowledge base does not "
            "describe; its canonical rules cover the default world's 16 objects",
        )
    candidates = []
    for label in known:
        try:
            candidates.append((label, canonical_parameters(slots, get_object(label))))
        except KeyError:
            continue
    if not candidates:
        return CheckResult.skip(
            NAME,
            "target not on the object",
            f"'{slots.target}' is not a target of {', '.join(known)}, so no rule applies "
            "(see appearance)",
        )
    note = ""
    if not confident:
        note = f" ({NOT_RECOGNISED}: {not_recognised_reason(belief, min_confidence)})"
    for label, expected in candidates:
        if all(parameters.get(name) == value for name, value in expected.items()):
            return CheckResult.ok(
                NAME, f"canonical for {describe(slots)} on {label}{note}", score=0.0
            )
    label, expected = candidates[0]
    target = get_object(label).target(slots.target)
    wrong = [
        f"{name} is {parameters.get(name)!r} but the rules give {value!r}"
        for name, value in expected.items()
        if parameters.get(name) != value
    ]
    if confident:
        return CheckResult.fail(
            NAME,
            "parameters break the canonical rules",
            f"{'; '.join(wrong)} (for {describe(slots)}, a {target.size.value} "
            f"{target.surface.value} region of {label})",
            float(len(wrong)),
        )
    return CheckResult.fail(
        NAME,
        "parameters fit no object with the target",
        f"{'; '.join(wrong)} (for {describe(slots)}, a {target.size.value} "
        f"{target.surface.value} region of {label}, the likeliest of the "
        f"{len(candidates)} objects that have '{slots.target}', and no other's rules give "
        f"these parameters either{note})",
        float(len(wrong)),
    )
