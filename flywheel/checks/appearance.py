"""Check (ii), appearance compatibility: the target named must exist on the object seen.

The object seen is a belief over the reference's object labels (see
:mod:`flywheel.checks.recognition`), pooled over the views of a key. A target fits when the
objects that have it hold at least ``min_share`` of that belief, so a confusion between two
similar objects never fails a target both have. Target vocabularies are the knowledge base's
for its objects and, for objects it does not describe (a plant's own parts), the targets the
reference's slots use on them. Generic targets fit every object.

The belief is used only when the recogniser is confident for the key: its likeliest object
holds at least ``min_confidence`` of it. Below that the check notes that the object was not
recognised with confidence and passes, since a wrong recognition would fail a correct label.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from flywheel.checks.results import CheckResult, Criterion
from flywheel.checks.triplets import Triplet
from flywheel.knowledge import OBJECTS_BY_ID, get_object, is_generic_target

NAME = Criterion.APPEARANCE

Belief = Mapping[str, float]
"""Object label -> probability that the photo shows it, summing to 1."""

NO_LABELS = "the reference has no object labels to recognise the photo by"
NOT_RECOGNISED = "object not recognised with confidence"


class Vocabulary:
    """Target names (casefolded) of every object label a reference knows."""

    def __init__(self, observed: Mapping[str, frozenset[str]]) -> None:
        self._observed = observed

    @classmethod
    def from_reference(cls, triplets: Iterable[Triplet]) -> Vocabulary:
        """The knowledge base's vocabularies, plus what the slots use on unknown objects."""
        observed: dict[str, set[str]] = {}
        for triplet in triplets:
            target = (triplet.slots or {}).get("target")
            if triplet.object and triplet.object not in OBJECTS_BY_ID and isinstance(target, str):
                observed.setdefault(triplet.object, set()).add(target.strip().casefold())
        return cls({label: frozenset(names) for label, names in observed.items()})

    def targets(self, label: str) -> frozenset[str]:
        if label in OBJECTS_BY_ID:
            return frozenset(name.casefold() for name in get_object(label).vocabulary)
        return self._observed.get(label, frozenset())

    def has(self, label: str, target: str) -> bool:
        return target.strip().casefold() in self.targets(label)


def describe_belief(belief: Belief, top: int = 2) -> str:
    """``pcb_green (92%), pcb_blue (6%)``: the likeliest objects."""
    ranked = sorted(belief.items(), key=lambda item: -item[1])[:top]
    return ", ".join(f"{label} ({share:.0%})" for label, share in ranked if share >= 0.005)


def recognised(belief: Belief, min_confidence: float) -> str | None:
    """The likeliest object when it holds at least ``min_confidence`` of ``belief``, else None."""
    if not belief:
        return None
    top = max(belief, key=lambda label: belief[label])
    return top if belief[top] >= min_confidence else None


def not_recognised_reason(belief: Belief, min_confidence: float) -> str:
    return (
        f"the photo looks like {describe_belief(belief)}, less than the {min_confidence:.0%} "
        "on one object needed to judge by it"
    )


def check_appearance(
    target: str | None,
    named_object: str | None,
    belief: Belief,
    vocabulary: Vocabulary,
    min_share: float,
    min_confidence: float,
) -> CheckResult:
    """Whether ``target`` (from the instruction) can be on the object the photo shows.

    ``named_object`` is the object the instruction names, if any: the target must be on it,
    and the photo must not rule it out.
    """
    if target is None:
        return CheckResult.skip(NAME, "no target", "no target could be read or was given")
    if is_generic_target(target):
        return CheckResult.ok(NAME, f"'{target}' is a generic target; it fits every object", 1.0)
    if not belief:
        return CheckResult.skip(NAME, "no object labels", NO_LABELS)
    seen = describe_belief(belief)
    if named_object is not None and not vocabulary.has(named_object, target):
        return CheckResult.fail(
            NAME,
            "target not on the named object",
            f"the instruction names {named_object}, which has no '{target}'; "
            f"its targets are {_listing(named_object, vocabulary)}",
            0.0,
        )
    if recognised(belief, min_confidence) is None:
        return CheckResult.skip(NAME, NOT_RECOGNISED, not_recognised_reason(belief, min_confidence))
    if named_object is not None and belief.get(named_object, 0.0) < min_share:
        return CheckResult.fail(
            NAME,
            "named object not seen",
            f"the instruction names {named_object} but the photo looks like {seen}",
            belief.get(named_object, 0.0),
        )
    having = {label: share for label, share in belief.items() if vocabulary.has(label, target)}
    plausibility = sum(having.values())
    if plausibility < min_share:
        owners = sorted({label for label in OBJECTS_BY_ID if vocabulary.has(label, target)})
        owners_text = ", ".join(owners) if owners else "no object the reference knows"
        top = max(belief, key=lambda label: belief[label])
        return CheckResult.fail(
            NAME,
            "target not on the object seen",
            f"'{target}' is not on the object seen: the photo looks like {seen}, whose "
            f"targets are {_listing(top, vocabulary)}; '{target}' is on {owners_text}",
            plausibility,
        )
    best = max(having, key=lambda label: having[label])
    return CheckResult.ok(
        NAME,
        f"'{target}' is on {best}, which the photo shows ({plausibility:.0%} of the belief "
        f"is on objects that have it)",
        plausibility,
    )


def _listing(label: str, vocabulary: Vocabulary) -> str:
    names = sorted(vocabulary.targets(label))
    return ", ".join(f"'{name}'" for name in names) if names else "unknown"
