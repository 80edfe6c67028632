"""Seeded fault injection: the five kinds of bad triplet the checks must catch.

Each key-level kind takes whole keys (every view of them), the out-of-profile kind takes single
samples from other keys, and no sample gets two faults, so every flagged sample can be traced
to the one fault it carries. Instructions are recomposed with the world's own generator, so a
faulty instruction reads like any other.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from enum import StrEnum

import numpy as np

from flywheel.checks.triplets import Triplet
from flywheel.knowledge import OBJECTS, OBJECTS_BY_ID, Coverage, ObjectSpec, Slots, Task
from flywheel.synth.instructions import compose_instruction
from scanhd.profile import ParameterSpec, SensorProfile


class FaultKind(StrEnum):
    WRONG_PARAMETERS = "wrong_parameters"
    """All views of a key: one to three parameters moved to another level."""
    CONTRADICTING_INSTRUCTION = "contradicting_instruction"
    """All views of a key: the instruction asks for another task; slots and parameters stay."""
    FOREIGN_TARGET = "foreign_target"
    """All views of a key: instruction and slots name a region the object does not have."""
    OUT_OF_PROFILE = "out_of_profile"
    """Single samples: one parameter set to a value that is not a level of the profile."""
    ODD_VIEW = "odd_view"
    """One view of a key: one parameter moved to another level, the other views untouched."""


KEY_KINDS = (
    FaultKind.WRONG_PARAMETERS,
    FaultKind.CONTRADICTING_INSTRUCTION,
    FaultKind.FOREIGN_TARGET,
    FaultKind.ODD_VIEW,
)


@dataclass(frozen=True)
class Injection:
    """The dataset with faults, and which samples carry which fault."""

    triplets: tuple[Triplet, ...]
    faults: Mapping[str, FaultKind]
    """Sample id -> the fault it carries; samples not listed are clean."""


def inject_faults(
    triplets: Sequence[Triplet],
    profile: SensorProfile,
    seed: int,
    *,
    keys_per_kind: int = 12,
    out_of_profile: int = 60,
) -> Injection:
    """Inject ``keys_per_kind`` keys of each key-level kind and ``out_of_profile`` samples.

    Only keys whose object the knowledge base describes and whose slots parse as an intent
    are used, since recomposing an instruction needs both. Raises ``ValueError`` when the
    dataset has too few such keys.
    """
    rng = np.random.default_rng(seed)
    rows_of: dict[str, list[int]] = {}
    for row, triplet in enumerate(triplets):
        if triplet.key is not None:
            rows_of.setdefault(triplet.key, []).append(row)
    usable = sorted(key for key, rows in rows_of.items() if _intent(triplets[rows[0]]))
    needed = keys_per_kind * len(KEY_KINDS) + 1
    if len(usable) < needed:
        raise ValueError(f"fault injection needs {needed} usable keys, the data has {len(usable)}")
    order = [usable[i] for i in rng.permutation(len(usable))]
    out = list(triplets)
    faults: dict[str, FaultKind] = {}
    for number, kind in enumerate(KEY_KINDS):
        for key in order[number * keys_per_kind : (number + 1) * keys_per_kind]:
            rows = rows_of[key]
            for row, triplet in _faulty_key(kind, [out[r] for r in rows], rows, profile, rng):
                out[row] = triplet
                faults[triplet.id] = kind
    spare = [row for key in order[len(KEY_KINDS) * keys_per_kind :] for row in rows_of[key]]
    for row in rng.choice(spare, size=min(out_of_profile, len(spare)), replace=False):
        triplet = out[int(row)]
        spec = profile.parameters[int(rng.integers(len(profile.parameters)))]
        parameters = {**triplet.parameters, spec.name: _off_level(spec, rng)}
        out[int(row)] = replace(triplet, parameters=parameters)
        faults[triplet.id] = FaultKind.OUT_OF_PROFILE
    return Injection(tuple(out), faults)


def _faulty_key(
    kind: FaultKind,
    views: list[Triplet],
    rows: list[int],
    profile: SensorProfile,
    rng: np.random.Generator,
) -> list[tuple[int, Triplet]]:
    """The replaced views of one key as ``(row, triplet)``."""
    first = views[0]
    if kind is FaultKind.ODD_VIEW:
        index = int(rng.integers(len(views)))
        changed = _moved(first.parameters, profile, rng, 1)
        return [(rows[index], replace(views[index], parameters=changed))]
    if kind is FaultKind.WRONG_PARAMETERS:
        changed = _moved(first.parameters, profile, rng, int(rng.integers(1, 4)))
        return [
            (row, replace(view, parameters=changed)) for row, view in zip(rows, views, strict=True)
        ]
    intent = _intent(first)
    if intent is None:
        raise ValueError(f"{first.id} has no intent to recompose")
    slots, obj = intent
    spoken = next(
        (name for name in obj.spoken_names if name.casefold() in first.instruction.casefold()),
        None,
    )
    if kind is FaultKind.CONTRADICTING_INSTRUCTION:
        said = Slots.for_task(_other_task(slots, rng), slots.target)
        instruction = compose_instruction(said, rng, object_name=spoken)
        return [
            (row, replace(view, instruction=instruction))
            for row, view in zip(rows, views, strict=True)
        ]
    target = _foreign_target(obj, rng)
    moved = Slots.for_task(slots.task, target)
    instruction = compose_instruction(moved, rng, object_name=spoken)
    return [
        (row, replace(view, instruction=instruction, slots=moved.as_dict()))
        for row, view in zip(rows, views, strict=True)
    ]


def _intent(triplet: Triplet) -> tuple[Slots, ObjectSpec] | None:
    obj = OBJECTS_BY_ID.get(triplet.object or "")
    if obj is None or triplet.slots is None:
        return None
    try:
        return Slots.from_dict(triplet.slots), obj
    except ValueError:
        return None


def _other_task(slots: Slots, rng: np.random.Generator) -> Task:
    """A task of another detail level that can be said of the same target."""
    choices = [
        task
        for task in Task
        if task.detail is not slots.detail
        and not (task.coverage is Coverage.LOCAL and slots.target == "whole object")
    ]
    return choices[int(rng.integers(len(choices)))]


def _foreign_target(obj: ObjectSpec, rng: np.random.Generator) -> str:
    """An object-specific target of another object that ``obj`` does not have."""
    own = {name.casefold() for name in obj.vocabulary}
    names = sorted(
        {t.name for other in OBJECTS for t in other.targets if t.name.casefold() not in own}
    )
    return names[int(rng.integers(len(names)))]


def _moved(
    parameters: Mapping[str, object], profile: SensorProfile, rng: np.random.Generator, count: int
) -> dict[str, object]:
    """``parameters`` with ``count`` of them moved to another level of the profile."""
    changed = dict(parameters)
    for k in rng.choice(len(profile.parameters), size=count, replace=False):
        spec = profile.parameters[int(k)]
        others = [level for level in spec.levels if level != parameters.get(spec.name)]
        changed[spec.name] = others[int(rng.integers(len(others)))]
    return changed


def _off_level(spec: ParameterSpec, rng: np.random.Generator) -> object:
    """A value of the right kind that is not one of ``spec``'s levels (never a near miss)."""
    if isinstance(spec.levels[0], str):
        return ("maximum", "auto", "extra high")[int(rng.integers(3))]
    numbers = [int(level) for level in spec.levels]
    candidates = [2 * max(numbers), (numbers[0] + numbers[1]) // 2 + 1, max(numbers) + 1]
    allowed = [value for value in candidates if value not in numbers]
    return allowed[int(rng.integers(len(allowed)))]
