"""The slot parser reads every phrasing the generator produces, and says why it cannot read."""

from __future__ import annotations

import numpy as np
import pytest

from flywheel.checks.parser import ParsedInstruction, Unreadable, parse_instruction
from flywheel.checks.triplets import Triplet
from flywheel.knowledge import OBJECTS, Coverage, Slots, Task
from flywheel.synth.instructions import compose_instruction


def test_every_generated_phrasing_parses_back_to_its_slots() -> None:
    rng = np.random.default_rng(2024)
    checked = 0
    for obj in OBJECTS:
        for task in Task:
            for target in obj.vocabulary:
                if task.coverage is Coverage.LOCAL and target == "whole object":
                    continue
                slots = Slots.for_task(task, target)
                for draw in range(12):
                    spoken = obj.spoken_names[draw % 3] if draw % 2 else None
                    text = compose_instruction(slots, rng, object_name=spoken)
                    parsed = parse_instruction(text)
                    assert isinstance(parsed, ParsedInstruction), (text, parsed)
                    assert parsed.slots == slots, text
                    assert parsed.object_id == (obj.id if spoken else None), text
                    checked += 1
    assert checked > 7000


def test_the_worlds_manifest_instructions_parse_to_their_slots(
    small_triplets: tuple[Triplet, ...],
) -> None:
    for triplet in small_triplets:
        parsed = parse_instruction(triplet.instruction)
        assert isinstance(parsed, ParsedInstruction), triplet.instruction
        assert parsed.slots.as_dict() == triplet.slots
        if parsed.object_id is not None:
            assert parsed.object_id == triplet.object


@pytest.mark.parametrize(
    ("text", "task", "target", "obj"),
    [
        (
            "Please take a close look at the USB connector on the green circuit board",
            Task.LOCAL_DETAIL,
            "USB connector",
            "pcb_green",
        ),
        ("check the measuring jaws up close", Task.LOCAL_DETAIL, "measuring jaws", None),
        (
            "Caliper: measure the measuring jaws",
            Task.METROLOGY,
            "measuring jaws",
            "caliper_aluminium",
        ),
        (
            "trace the rough silhouette of all the heatsink fins",
            Task.GLOBAL_OUTLINE,
            "heatsink fins",
            None,
        ),
        (
            "register the entire black pliers with the CAD model",
            Task.REGISTRATION,
            "whole object",
            "pliers_black",
        ),
        ("just the perimeter, quick outline", Task.LOCAL_OUTLINE, "outer contour", None),
    ],
)
def test_hand_written_instructions_are_read_from_their_words(
    text: str, task: Task, target: str, obj: str | None
) -> None:
    parsed = parse_instruction(text)
    assert parsed == ParsedInstruction(Slots.for_task(task, target), obj)


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("check it up close", "names no region"),
        ("check the tip and the handle up close", "several regions ('tip', 'handle')"),
        ("the solder joints on the green PCB", "no words saying how closely"),
        ("measure the leads and check them up close", "mixes 'close-look', 'measuring' words"),
        ("measure the entire handle precisely", "measuring words cannot apply to a whole region"),
        ("scan the slot of the caliper next to the wrench closely", "several objects"),
    ],
)
def test_an_unreadable_instruction_says_why(text: str, reason: str) -> None:
    parsed = parse_instruction(text)
    assert isinstance(parsed, Unreadable)
    assert reason in parsed.reason
