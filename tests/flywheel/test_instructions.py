"""Instructions say what to inspect and how closely, in varied words, never a setting."""

from __future__ import annotations

import re
from collections.abc import Iterator

import numpy as np
import pytest

from flywheel.knowledge import OBJECTS, Coverage, Detail, ObjectSpec, Slots, Task
from flywheel.synth.instructions import compose_instruction
from tests.flywheel.conftest import SCANNER_WORDS

CUES = {
    "coarse": re.compile(r"outline|at a glance|rough|coarse|silhouette|quick"),
    "fine": re.compile(r"up close|close look|closely|fine detail|detailed|small flaw|tiny defect"),
    "measure": re.compile(r"measur|dimension|toleranc|precise"),
    "register": re.compile(r"regist|align"),
}
FAMILY = {
    Task.GLOBAL_OUTLINE: "coarse",
    Task.LOCAL_OUTLINE: "coarse",
    Task.GLOBAL_DETAIL: "fine",
    Task.LOCAL_DETAIL: "fine",
    Task.METROLOGY: "measure",
    Task.REGISTRATION: "register",
}
GLOBAL_CUE = re.compile(r"\b(whole|entire|complete|all (of )?the)\b")


def intents() -> Iterator[tuple[ObjectSpec, Slots]]:
    """Every intent the world can ask for, on every object."""
    for obj in OBJECTS:
        for task in Task:
            for name in obj.vocabulary:
                if task.coverage is Coverage.LOCAL and name == "whole object":
                    continue
                yield obj, Slots.for_task(task, name)


def realisations(draws: int = 3) -> Iterator[tuple[ObjectSpec, Slots, str, str | None]]:
    rng = np.random.default_rng(11)
    for obj, slots in intents():
        for k in range(draws):
            spoken = obj.spoken_names[k % len(obj.spoken_names)] if k % 2 else None
            yield obj, slots, compose_instruction(slots, rng, object_name=spoken), spoken


def test_no_instruction_names_a_scanner_setting() -> None:
    for _, _, text, _ in realisations():
        assert not SCANNER_WORDS.search(text), text


def test_the_task_is_recoverable_from_the_words() -> None:
    for _, slots, text, spoken in realisations():
        words = text.casefold().replace(slots.target.casefold(), " ")
        if spoken is not None:
            words = words.replace(spoken.casefold(), " ")
        found = {family for family, cue in CUES.items() if cue.search(words)}
        assert found == {FAMILY[slots.task]}, text
        assert bool(GLOBAL_CUE.search(words)) == (slots.coverage is Coverage.GLOBAL), text


def test_the_object_is_named_exactly_when_asked() -> None:
    for obj, _, text, spoken in realisations():
        named = [name for name in obj.spoken_names if name.casefold() in text.casefold()]
        assert bool(named) == (spoken is not None), text


def test_object_specific_targets_appear_verbatim() -> None:
    for obj, slots, text, _ in realisations(draws=2):
        if slots.target in {target.name for target in obj.targets}:
            assert slots.target.casefold() in text.casefold(), text


def test_the_same_generator_state_gives_the_same_words() -> None:
    slots = Slots.for_task(Task.LOCAL_DETAIL, "solder joints")
    first = compose_instruction(slots, np.random.default_rng(5), object_name="green PCB")
    again = compose_instruction(slots, np.random.default_rng(5), object_name="green PCB")
    assert first == again


def test_language_varies_for_one_intent() -> None:
    rng = np.random.default_rng(0)
    slots = Slots.for_task(Task.METROLOGY, "leads")
    texts = {compose_instruction(slots, rng) for _ in range(300)}
    assert len(texts) >= 60
    assert any(text.endswith("?") for text in texts), "some are polite questions"
    assert any(not text.endswith((".", "?")) for text in texts), "some are terse notes"
    assert any(text[0].isupper() and "," in text for text in texts)


def test_generic_targets_without_the_object_leave_the_surface_to_the_photo() -> None:
    slots = Slots.for_task(Task.GLOBAL_OUTLINE, "whole object")
    rng = np.random.default_rng(3)
    texts = [compose_instruction(slots, rng) for _ in range(50)]
    for text in texts:
        assert not any(name in text for obj in OBJECTS for name in obj.spoken_names), text


def test_a_local_task_cannot_target_the_whole_object() -> None:
    slots = Slots(Task.LOCAL_DETAIL, Coverage.LOCAL, "whole object", Detail.FINE)
    with pytest.raises(ValueError, match="whole object"):
        compose_instruction(slots, np.random.default_rng(0))
