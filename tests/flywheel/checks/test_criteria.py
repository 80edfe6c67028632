"""Each check on hand-made inputs: it passes what is right and fails what is wrong, with why."""

from __future__ import annotations

import json

import pytest

from flywheel.checks.appearance import Vocabulary, check_appearance
from flywheel.checks.cross_view import View, check_key
from flywheel.checks.instruction import check_instruction
from flywheel.checks.knowledge import check_knowledge
from flywheel.checks.parser import Unreadable, parse_instruction
from flywheel.checks.physical import check_physical
from flywheel.checks.triplets import Triplet
from scanhd.profile import SensorProfile, parse_profile
from tests.flywheel.checks.conftest import CANONICAL, SOLDER_SLOTS

SOLDER = parse_instruction("Check the solder joints on the green PCB up close")
SOLDER_UNNAMED = parse_instruction("check the solder joints up close")
NO_PLANT = Vocabulary({})


def test_instruction_passes_when_the_words_express_the_slots() -> None:
    result = check_instruction(SOLDER, SOLDER_SLOTS)
    assert result.passed and not result.skipped
    assert "local_detail (fine, local) on 'solder joints'" in result.reason


def test_instruction_fails_naming_the_detail_that_differs() -> None:
    coarse = parse_instruction("get a quick outline of the solder joints")
    result = check_instruction(coarse, SOLDER_SLOTS)
    assert not result.passed
    assert result.cause == "slots differ: detail"
    assert "instruction asks for 'coarse' detail but slots say 'fine'" in result.reason
    assert "the task reads as 'local_outline', not 'local_detail'" in result.reason


def test_instruction_fails_naming_a_different_target_and_coverage() -> None:
    other = parse_instruction("take a close look at all the header pins")
    result = check_instruction(other, SOLDER_SLOTS)
    assert result.cause == "slots differ: coverage, target"
    assert "instruction names 'header pins' but slots say 'solder joints'" in result.reason
    assert "a global scan but slots say 'local'" in result.reason


def test_instruction_fails_on_unreadable_text_and_on_slots_outside_the_taxonomy() -> None:
    unreadable = check_instruction(Unreadable("names no region"), SOLDER_SLOTS)
    assert (
        not unreadable.passed
        and unreadable.reason == "cannot read the instruction: it names no region"
    )
    bad = check_instruction(SOLDER, {**SOLDER_SLOTS, "detail": "precise"})
    assert not bad.passed and bad.cause == "slots are not an intent"
    assert "task local_detail has coverage local and detail fine" in bad.reason


def test_instruction_without_slots_is_skipped_with_what_it_reads() -> None:
    result = check_instruction(SOLDER, None)
    assert result.passed and result.skipped
    assert "reads as local_detail" in result.reason


def test_physical_passes_a_configuration_of_the_profile(profile: SensorProfile) -> None:
    assert check_physical(profile, CANONICAL).passed


def test_physical_names_every_value_off_the_profile_and_never_snaps(
    profile: SensorProfile,
) -> None:
    result = check_physical(
        profile, {**CANONICAL, "exposure_time": 480, "light_intensity": "maximum"}
    )
    assert not result.passed and result.score == 2.0
    assert result.cause == "value not a level of the profile"
    assert (
        "exposure_time: 480 us is not a level of this sensor profile; allowed: [60, 120, 240]"
        in result.reason
    )
    assert "light_intensity: 'maximum'" in result.reason


def test_physical_names_missing_and_unknown_parameters(profile: SensorProfile) -> None:
    given = {name: value for name, value in CANONICAL.items() if name != "exposure_time"}
    result = check_physical(profile, {**given, "gain": 3})
    assert not result.passed
    assert "gain: not a parameter of the profile keyence-ljx8200" in result.reason
    assert "exposure_time: missing" in result.reason


def test_physical_applies_the_exposure_limit_of_the_profile() -> None:
    fast = parse_profile(
        json.dumps(
            {
                "name": "fast",
                "parameters": [
                    {"name": "sampling_frequency", "unit": "Hz", "levels": [1000, 4000]},
                    {"name": "exposure_time", "unit": "us", "levels": [60, 480]},
                ],
                "exposure_limit": {
                    "exposure": "exposure_time",
                    "frequency": "sampling_frequency",
                    "duty_margin": 0.9,
                },
            }
        ),
        "fast.json",
    )
    assert check_physical(fast, {"sampling_frequency": 1000, "exposure_time": 480}).passed
    result = check_physical(fast, {"sampling_frequency": 4000, "exposure_time": 480})
    assert not result.passed and result.cause == "combination not allowed by the profile"
    assert "does not fit in the sampling period at 4000 Hz" in result.reason


def test_appearance_passes_a_target_of_the_object_seen() -> None:
    result = check_appearance(
        "solder joints", None, {"pcb_green": 0.9, "wrench_chrome": 0.1}, NO_PLANT, 0.1, 0.9
    )
    assert result.passed and result.score == pytest.approx(0.9)


def test_appearance_passes_a_target_two_confused_objects_share() -> None:
    belief = {"pcb_green": 0.5, "pcb_blue": 0.5}
    assert check_appearance("mounting holes", None, belief, NO_PLANT, 0.1, 0.9).passed
    assert not check_appearance(
        "USB connector", None, {"pcb_blue": 0.95, "pcb_green": 0.05}, NO_PLANT, 0.1, 0.9
    ).passed


def test_appearance_fails_a_target_the_object_seen_lacks() -> None:
    result = check_appearance(
        "jaw", None, {"phone_matte": 0.97, "wrench_chrome": 0.03}, NO_PLANT, 0.1, 0.9
    )
    assert not result.passed and result.cause == "target not on the object seen"
    assert "the photo looks like phone_matte (97%), wrench_chrome (3%)" in result.reason
    assert "'jaw' is on pliers_black, wrench_chrome" in result.reason


def test_appearance_fails_a_target_the_named_object_lacks() -> None:
    result = check_appearance("jaw", "phone_matte", {"phone_matte": 1.0}, NO_PLANT, 0.1, 0.9)
    assert not result.passed and result.cause == "target not on the named object"
    assert "the instruction names phone_matte, which has no 'jaw'" in result.reason


def test_appearance_fails_when_the_photo_rules_out_the_named_object() -> None:
    result = check_appearance(
        "handle",
        "screwdriver_steel",
        {"wrench_chrome": 0.99, "screwdriver_steel": 0.01},
        NO_PLANT,
        0.1,
        0.9,
    )
    assert not result.passed and result.cause == "named object not seen"


def test_generic_targets_fit_every_object() -> None:
    result = check_appearance("outer contour", None, {"plant_bracket": 1.0}, NO_PLANT, 0.1, 0.9)
    assert result.passed and "generic" in result.reason


def test_appearance_learns_a_plant_objects_targets_from_its_reference() -> None:
    reference = [
        Triplet("a", "x", {}, {"target": "weld seam"}, "k1", "plant_bracket"),
        Triplet("b", "x", {}, {"target": "bolt hole"}, "k2", "plant_flange"),
    ]
    vocabulary = Vocabulary.from_reference(reference)
    assert check_appearance(
        "weld seam", None, {"plant_bracket": 0.9, "plant_flange": 0.1}, vocabulary, 0.1, 0.9
    ).passed
    result = check_appearance("weld seam", None, {"plant_flange": 1.0}, vocabulary, 0.1, 0.9)
    assert not result.passed and "'bolt hole'" in result.reason


def test_knowledge_passes_canonical_parameters_and_fails_others_with_the_rule() -> None:
    assert check_knowledge(SOLDER, CANONICAL, {"pcb_green": 1.0}, 0.1, 0.9).passed
    result = check_knowledge(
        SOLDER, {**CANONICAL, "exposure_time": 60}, {"pcb_green": 1.0}, 0.1, 0.9
    )
    assert not result.passed and result.score == 1.0
    assert "exposure_time is 60 but the rules give 120" in result.reason
    assert "a small mixed region of pcb_green" in result.reason


def test_knowledge_accepts_the_rules_of_any_plausible_object() -> None:
    # 'handle' is specular on the wrench (exposure 60) and neutral on the screwdriver (120).
    look = parse_instruction("take a close look at the handle")
    on_screwdriver = {
        "sampling_frequency": 1000,
        "measurement_range_x": "half",
        "exposure_time": 240,
        "cmos_dynamic_range": 1,
        "light_intensity": "normal",
    }
    belief = {"wrench_chrome": 0.6, "screwdriver_steel": 0.4}
    assert check_knowledge(look, on_screwdriver, belief, 0.1, 0.9).passed
    assert not check_knowledge(
        look, on_screwdriver, {"wrench_chrome": 0.95, "screwdriver_steel": 0.05}, 0.1, 0.9
    ).passed


def test_an_object_not_recognised_with_confidence_is_a_note_not_a_failure() -> None:
    # The photo looks like a phone or a wrench, neither with 90%: the solder joints and the
    # green PCB's parameters are not judged by either.
    belief = {"phone_matte": 0.6, "wrench_chrome": 0.35, "pcb_green": 0.05}
    appearance = check_appearance("solder joints", None, belief, NO_PLANT, 0.1, 0.9)
    assert appearance.passed and appearance.skipped
    assert appearance.cause == "object not recognised with confidence"
    assert "phone_matte (60%), wrench_chrome (35%), less than the 90%" in appearance.reason
    knowledge = check_knowledge(SOLDER_UNNAMED, CANONICAL, belief, 0.1, 0.9)
    assert knowledge.passed and not knowledge.skipped
    assert "on pcb_green (object not recognised with confidence" in knowledge.reason
    # Confident, the same belief on the phone alone fails both.
    sure = {"phone_matte": 0.95, "pcb_green": 0.05}
    assert not check_appearance("solder joints", None, sure, NO_PLANT, 0.1, 0.9).passed
    assert check_knowledge(SOLDER_UNNAMED, CANONICAL, sure, 0.1, 0.9).cause == (
        "target not on the object"
    )


def test_without_a_confident_object_knowledge_fails_what_no_object_with_the_target_allows() -> None:
    belief = {"phone_matte": 0.6, "wrench_chrome": 0.35, "pcb_green": 0.05}
    wrong = {**CANONICAL, "exposure_time": 240}
    result = check_knowledge(SOLDER_UNNAMED, wrong, belief, 0.1, 0.9)
    assert not result.passed and result.cause == "parameters fit no object with the target"
    assert "exposure_time is 240 but the rules give 120" in result.reason
    assert "objects that have 'solder joints'" in result.reason
    # Much belief on an object the knowledge base does not describe: no rule is applied.
    plant = {"plant_bracket": 0.5, "pcb_green": 0.5}
    skipped = check_knowledge(SOLDER_UNNAMED, wrong, plant, 0.1, 0.9)
    assert skipped.skipped and skipped.cause == "object not recognised with confidence"


def test_knowledge_is_skipped_for_objects_the_knowledge_base_does_not_describe() -> None:
    result = check_knowledge(SOLDER_UNNAMED, CANONICAL, {"plant_bracket": 1.0}, 0.1, 0.9)
    assert result.passed and result.skipped
    assert "plant_bracket (100%), which the knowledge base does not describe" in result.reason
    unreadable = check_knowledge(
        Unreadable("names no region"), CANONICAL, {"pcb_green": 1.0}, 0.1, 0.9
    )
    assert unreadable.skipped and unreadable.cause == "instruction unreadable"


def _views(count: int, predicted: list[int] | None = None) -> list[View]:
    levels = (60, 120, 240)
    chosen = predicted or [1] * count
    return [
        View(f"v{i}", CANONICAL, {**CANONICAL, "exposure_time": levels[chosen[i]]})
        for i in range(count)
    ]


def test_cross_view_passes_views_that_share_parameters_and_predictions() -> None:
    results = check_key("k1", _views(27), 0.4)
    assert all(result.passed and not result.skipped for result in results.values())


def test_cross_view_names_the_one_view_with_other_parameters() -> None:
    views = _views(27)
    views[5] = View("v5", {**CANONICAL, "exposure_time": 240}, views[5].predicted)
    results = check_key("k1", views, 0.4)
    assert [view_id for view_id, result in results.items() if not result.passed] == ["v5"]
    assert "exposure_time 240 here, 120 on the others" in results["v5"].reason
    assert "the other 26 views of key k1" in results["v5"].reason


def test_a_key_whose_predictions_split_passes_with_a_note_naming_the_views() -> None:
    split = [0] * 10 + [1] * 9 + [2] * 8
    results = check_key("k1", _views(27, split), 0.4)
    assert all(result.passed and not result.skipped for result in results.values())
    assert {result.cause for result in results.values()} == {"predictions differ across views"}
    reason = results["v0"].reason
    assert (
        "exposure_time splits across the 27 views of key k1 (60 on 10, 120 on 9, 240 on 8)"
        in reason
    )
    assert "views away from 60: v10, v11" in reason and "and 11 more" in reason
    assert all(
        result.passed for result in check_key("k1", _views(27, [0] * 12 + [1] * 15), 0.4).values()
    )


def test_a_single_view_has_nothing_to_compare() -> None:
    assert check_key("k1", _views(1), 0.4)["v0"].skipped


def test_a_tie_between_configurations_fails_every_view() -> None:
    views = _views(2)
    views[1] = View("v1", {**CANONICAL, "exposure_time": 240}, views[1].predicted)
    assert not any(result.passed for result in check_key("k1", views, 0.4).values())
