"""The instruction-parameter refiner ``G_refine(t, o, s, theta, Delta_fb)`` of the flywheel.

Pluggable (:class:`Refiner`); the default, :class:`KnowledgeRefiner`, proposes a revision from
the scanning prior knowledge and the evidence at hand:

- when the instruction does not say what the slots say, the instruction is rewritten from the
  slots;
- when the object and the intent are known, the parameters are the canonical rules' answer;
- when a scan came out wrong (``saturated``, ``clipped``, ``dropouts``, ``too_sparse``), the
  used parameters are moved one level in the direction the outcome asks for.

A suggestion is only shown to the reviewer; nothing becomes canonical from it on its own
unless the service's ``refiner_auto_accept`` setting says so.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from flywheel.checks.parser import ParsedInstruction, parse_instruction
from flywheel.knowledge import OBJECTS_BY_ID, Slots, canonical_parameters, get_object
from flywheel.store.models import Sample
from flywheel.synth.instructions import compose_instruction
from scanhd.errors import InvalidConfigurationError
from scanhd.profile import Level, SensorProfile

OUTCOME_MOVES: Mapping[str, tuple[tuple[str, int], ...]] = {
    # A saturated profile has too much light on the sensor: shorter exposure, less light.
    "saturated": (("exposure_time", -1), ("light_intensity", -1)),
    # Dropouts are too little light returned: longer exposure, more light.
    "dropouts": (("exposure_time", 1), ("light_intensity", 1)),
    # Clipped: the part left the measured width.
    "clipped": (("measurement_range_x", -1),),
    # Too sparse: not enough profiles along the path.
    "too_sparse": (("sampling_frequency", 1),),
}
"""Level moves per bad outcome; ``measurement_range_x`` levels run full -> quarter, so -1 widens."""


@dataclass(frozen=True)
class Suggestion:
    parameters: dict[str, Level] | None
    instruction: str | None
    rationale: list[str]

    def to_json(self) -> dict[str, Any]:
        return {
            "parameters": self.parameters,
            "instruction": self.instruction,
            "rationale": self.rationale,
        }


@dataclass(frozen=True)
class RefinementInput:
    """What the refiner may look at: the triplet, why it is under review, what a person said."""

    instruction: str
    parameters: Mapping[str, object]
    slots: Mapping[str, object] | None
    object_id: str | None
    failing: Sequence[Mapping[str, Any]]
    outcome: str | None = None
    feedback: Sequence[Mapping[str, str]] = ()


class Refiner(Protocol):
    def suggest(self, item: RefinementInput) -> Suggestion | None:
        """A proposed revision, or ``None`` when there is nothing to propose."""
        ...


class KnowledgeRefiner:
    """Suggestions from the knowledge base's rules and the scan's outcome."""

    def __init__(self, profile: SensorProfile, seed: int = 0) -> None:
        self.profile = profile
        self.seed = seed

    def suggest(self, item: RefinementInput) -> Suggestion | None:
        rationale: list[str] = []
        slots = _slots(item.slots)
        parsed = parse_instruction(item.instruction)
        instruction = None
        if slots is not None and (
            not isinstance(parsed, ParsedInstruction) or parsed.slots != slots
        ):
            instruction = self._instruction_for(slots, item.object_id)
            if instruction is not None:
                rationale.append(
                    f"the instruction does not express the intent slots "
                    f"({slots.task.value} on {slots.target}); rewritten from them"
                )
        intent = slots or (parsed.slots if isinstance(parsed, ParsedInstruction) else None)
        parameters = self._canonical(intent, item.object_id, rationale)
        if parameters is None and item.outcome is not None and item.outcome in OUTCOME_MOVES:
            parameters = self._moved(item.parameters, item.outcome, rationale)
        if parameters is not None and dict(parameters) == dict(item.parameters):
            parameters = None
        if parameters is None and instruction is None:
            return None
        return Suggestion(parameters, instruction, rationale)

    def _instruction_for(self, slots: Slots, object_id: str | None) -> str | None:
        known = OBJECTS_BY_ID.get(object_id or "")
        name = known.spoken_names[0] if known is not None and known.spoken_names else None
        rng = np.random.default_rng(self.seed)
        try:
            return compose_instruction(slots, rng, object_name=name)
        except ValueError:
            return None

    def _canonical(
        self, slots: Slots | None, object_id: str | None, rationale: list[str]
    ) -> dict[str, Level] | None:
        if slots is None or object_id is None or object_id not in OBJECTS_BY_ID:
            return None
        try:
            parameters = canonical_parameters(slots, get_object(object_id))
        except KeyError:
            return None
        rationale.append(
            f"the canonical rules for {slots.task.value} on '{slots.target}' of {object_id}"
        )
        return dict(parameters)

    def _moved(
        self, used: Mapping[str, object], outcome: str, rationale: list[str]
    ) -> dict[str, Level] | None:
        try:
            moved = self.profile.decode(self.profile.encode(used))
        except InvalidConfigurationError:
            return None
        changed = []
        for name, step in OUTCOME_MOVES[outcome]:
            spec = self.profile.spec(name)
            index = spec.levels.index(moved[name]) + step
            if not 0 <= index < len(spec.levels):
                continue
            trial = {**moved, name: spec.levels[index]}
            try:
                self.profile.encode(trial)
            except InvalidConfigurationError:
                continue  # e.g. a longer exposure that no longer fits the sampling period
            changed.append(f"{name} {moved[name]} -> {trial[name]}")
            moved = trial
        if not changed:
            return None
        rationale.append(f"the scan came out {outcome}: " + ", ".join(changed))
        return moved


def _slots(raw: Mapping[str, object] | None) -> Slots | None:
    if not raw:
        return None
    try:
        return Slots.from_dict(raw)
    except ValueError:
        return None


def suggestion_for(
    refiner: Refiner | None,
    sample: Sample,
    failing: Sequence[Mapping[str, Any]],
    *,
    outcome: str | None = None,
) -> dict[str, Any] | None:
    """The refiner's suggestion for a stored sample, as JSON for its review item."""
    if refiner is None:
        return None
    suggestion = refiner.suggest(
        RefinementInput(
            instruction=sample.instruction,
            parameters=sample.parameters,
            slots=sample.slots,
            object_id=sample.object_id,
            failing=failing,
            outcome=outcome,
        )
    )
    return suggestion.to_json() if suggestion is not None else None
