"""Fault injection: seeded, one fault per sample, each kind of fault as described."""

from __future__ import annotations

from collections import Counter

import pytest

from flywheel.checks.faults import FaultKind, Injection, inject_faults
from flywheel.checks.parser import ParsedInstruction, parse_instruction
from flywheel.checks.physical import check_physical
from flywheel.checks.triplets import Triplet
from flywheel.knowledge import get_object
from scanhd.profile import SensorProfile


@pytest.fixture(scope="module")
def injection(profile: SensorProfile, small_triplets: tuple[Triplet, ...]) -> Injection:
    return inject_faults(small_triplets, profile, 4, keys_per_kind=2, out_of_profile=5)


def _faulty(
    injection: Injection, kind: FaultKind, original: tuple[Triplet, ...]
) -> list[tuple[Triplet, Triplet]]:
    return [
        (before, after)
        for before, after in zip(original, injection.triplets, strict=True)
        if injection.faults.get(after.id) is kind
    ]


def test_injection_is_seeded_and_marks_exactly_the_changed_samples(
    profile: SensorProfile, small_triplets: tuple[Triplet, ...], injection: Injection
) -> None:
    again = inject_faults(small_triplets, profile, 4, keys_per_kind=2, out_of_profile=5)
    assert again == injection
    other = inject_faults(small_triplets, profile, 5, keys_per_kind=2, out_of_profile=5)
    assert other.faults != injection.faults
    changed = {a.id for a, b in zip(small_triplets, injection.triplets, strict=True) if a != b}
    assert changed == set(injection.faults)
    views = 27
    assert Counter(injection.faults.values()) == {
        FaultKind.WRONG_PARAMETERS: 2 * views,
        FaultKind.CONTRADICTING_INSTRUCTION: 2 * views,
        FaultKind.FOREIGN_TARGET: 2 * views,
        FaultKind.ODD_VIEW: 2,
        FaultKind.OUT_OF_PROFILE: 5,
    }


def test_wrong_parameters_are_valid_shared_by_the_key_and_not_the_original(
    profile: SensorProfile, small_triplets: tuple[Triplet, ...], injection: Injection
) -> None:
    pairs = _faulty(injection, FaultKind.WRONG_PARAMETERS, small_triplets)
    by_key = {after.key: after.parameters for _, after in pairs}
    for before, after in pairs:
        assert after.parameters == by_key[after.key] != before.parameters
        assert check_physical(profile, after.parameters).passed


def test_a_contradicting_instruction_asks_for_another_detail_on_the_same_target(
    small_triplets: tuple[Triplet, ...], injection: Injection
) -> None:
    for before, after in _faulty(injection, FaultKind.CONTRADICTING_INSTRUCTION, small_triplets):
        parsed = parse_instruction(after.instruction)
        assert isinstance(parsed, ParsedInstruction) and before.slots is not None
        assert after.slots == before.slots and after.parameters == before.parameters
        assert parsed.slots.target == before.slots["target"]
        assert parsed.slots.detail.value != before.slots["detail"]


def test_a_foreign_target_is_said_and_labelled_but_not_on_the_object(
    small_triplets: tuple[Triplet, ...], injection: Injection
) -> None:
    for before, after in _faulty(injection, FaultKind.FOREIGN_TARGET, small_triplets):
        assert after.slots is not None and before.object is not None
        target = str(after.slots["target"])
        assert target.casefold() not in {n.casefold() for n in get_object(before.object).vocabulary}
        parsed = parse_instruction(after.instruction)
        assert isinstance(parsed, ParsedInstruction) and parsed.slots.as_dict() == after.slots


def test_an_odd_view_is_one_view_of_its_key_and_off_profile_values_are_not_levels(
    profile: SensorProfile, small_triplets: tuple[Triplet, ...], injection: Injection
) -> None:
    odd = _faulty(injection, FaultKind.ODD_VIEW, small_triplets)
    assert len({after.key for _, after in odd}) == len(odd)
    for before, after in odd:
        assert sum(after.parameters[k] != before.parameters[k] for k in profile.names) == 1
    for _, after in _faulty(injection, FaultKind.OUT_OF_PROFILE, small_triplets):
        assert not check_physical(profile, after.parameters).passed


def test_too_small_a_dataset_is_refused(
    profile: SensorProfile, small_triplets: tuple[Triplet, ...]
) -> None:
    with pytest.raises(ValueError, match="needs 41 usable keys"):
        inject_faults(small_triplets, profile, 0, keys_per_kind=10)
