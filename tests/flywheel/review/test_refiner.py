"""The knowledge refiner's suggestions."""

from __future__ import annotations

import numpy as np

from flywheel.checks.parser import ParsedInstruction, parse_instruction
from flywheel.knowledge import OBJECTS, Slots, Task, canonical_parameters
from flywheel.review.refiner import KnowledgeRefiner, RefinementInput
from flywheel.synth.instructions import compose_instruction
from scanhd.profile import SensorProfile

OBJECT = OBJECTS[0]
TARGET = OBJECT.targets[0].name


def item(**changes: object) -> RefinementInput:
    slots = Slots.for_task(Task.LOCAL_DETAIL, TARGET)
    fields: dict[str, object] = {
        "instruction": compose_instruction(slots, np.random.default_rng(1)),
        "parameters": dict(canonical_parameters(slots, OBJECT)),
        "slots": slots.as_dict(),
        "object_id": OBJECT.id,
        "failing": [],
    }
    fields.update(changes)
    return RefinementInput(**fields)  # type: ignore[arg-type]


def test_a_consistent_sample_gets_no_suggestion(profile: SensorProfile) -> None:
    assert KnowledgeRefiner(profile).suggest(item()) is None


def test_wrong_parameters_get_the_canonical_ones(profile: SensorProfile) -> None:
    right = item().parameters
    wrong = {**right, "sampling_frequency": 100 if right["sampling_frequency"] != 100 else 500}
    suggestion = KnowledgeRefiner(profile).suggest(item(parameters=wrong))
    assert suggestion is not None
    assert suggestion.parameters == dict(right)
    assert suggestion.instruction is None
    assert "canonical rules" in suggestion.rationale[0]


def test_an_instruction_that_contradicts_its_slots_is_rewritten_from_them(
    profile: SensorProfile,
) -> None:
    other = Slots.for_task(Task.GLOBAL_OUTLINE, TARGET)
    contradicting = compose_instruction(other, np.random.default_rng(2))
    suggestion = KnowledgeRefiner(profile).suggest(item(instruction=contradicting))
    assert suggestion is not None and suggestion.instruction is not None
    parsed = parse_instruction(suggestion.instruction)
    assert isinstance(parsed, ParsedInstruction)
    assert parsed.slots == Slots.from_dict(item().slots)  # type: ignore[arg-type]


def test_a_saturated_scan_of_an_unknown_part_moves_exposure_and_light_down(
    profile: SensorProfile,
) -> None:
    used = {
        "sampling_frequency": 500,
        "measurement_range_x": "half",
        "exposure_time": 120,
        "cmos_dynamic_range": 5,
        "light_intensity": "normal",
    }
    unknown = item(parameters=used, slots=None, object_id=None, outcome="saturated")
    suggestion = KnowledgeRefiner(profile).suggest(unknown)
    assert suggestion is not None
    assert suggestion.parameters == {**used, "exposure_time": 60, "light_intensity": "low"}
    assert "saturated" in suggestion.rationale[0]


def test_a_move_that_would_break_the_profile_is_not_suggested(profile: SensorProfile) -> None:
    used = {
        "sampling_frequency": 100,
        "measurement_range_x": "full",
        "exposure_time": 60,
        "cmos_dynamic_range": 5,
        "light_intensity": "low",
    }
    unknown = item(parameters=used, slots=None, object_id=None, outcome="saturated")
    assert KnowledgeRefiner(profile).suggest(unknown) is None  # nothing lower to go to
