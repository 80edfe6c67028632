"""The knowledge base as data: the 16 objects, the vocabulary and the canonical rules."""

from __future__ import annotations

import itertools

import pytest

from flywheel.knowledge import (
    GENERIC_TARGET_NAMES,
    OBJECTS,
    Coverage,
    Detail,
    Size,
    Slots,
    Surface,
    Task,
    canonical_parameters,
    get_object,
    is_generic_target,
    objects_with_target,
    specific_target_names,
)
from scanhd.profile import load_profile

# Section 4 of the knowledge base, verbatim: id -> (category, default surface, targets).
KB_OBJECTS = {
    "phone_glossy": (
        "phone",
        "specular",
        [
            ("screen", "large", "specular"),
            ("camera module", "small", "specular"),
            ("charging port", "small", "dark"),
        ],
    ),
    "phone_matte": (
        "phone",
        "neutral",
        [
            ("back cover", "large", "neutral"),
            ("camera bump", "small", "specular"),
            ("logo", "small", "neutral"),
        ],
    ),
    "pcb_green": (
        "pcb",
        "mixed",
        [
            ("solder joints", "small", "mixed"),
            ("silkscreen markings", "small", "neutral"),
            ("header pins", "small", "specular"),
            ("component area", "large", "mixed"),
        ],
    ),
    "pcb_blue": (
        "pcb",
        "mixed",
        [
            ("edge connector", "small", "specular"),
            ("capacitor bank", "large", "mixed"),
            ("mounting holes", "small", "neutral"),
        ],
    ),
    "pcb_black_dense": (
        "pcb",
        "dark",
        [("BGA footprint", "small", "mixed"), ("board edge", "large", "dark")],
    ),
    "gpu_heatsink": (
        "gpu",
        "specular",
        [
            ("heatsink fins", "large", "specular"),
            ("fan hub", "small", "dark"),
            ("PCIe connector", "small", "specular"),
        ],
    ),
    "gpu_board": (
        "gpu",
        "mixed",
        [
            ("VRM area", "large", "mixed"),
            ("memory chips", "small", "dark"),
            ("GPU die", "small", "specular"),
        ],
    ),
    "ic_qfp": (
        "ic_module",
        "mixed",
        [("leads", "small", "specular"), ("package marking", "small", "dark")],
    ),
    "ic_bga": (
        "ic_module",
        "dark",
        [("solder balls", "small", "specular"), ("substrate", "large", "neutral")],
    ),
    "wrench_chrome": (
        "tool",
        "specular",
        [("jaw", "small", "specular"), ("handle", "large", "specular")],
    ),
    "pliers_black": (
        "tool",
        "dark",
        [("cutting edge", "small", "dark"), ("pivot joint", "small", "dark")],
    ),
    "caliper_aluminium": (
        "tool",
        "neutral",
        [("scale markings", "small", "neutral"), ("measuring jaws", "small", "specular")],
    ),
    "screwdriver_steel": (
        "tool",
        "mixed",
        [("tip", "small", "specular"), ("handle", "large", "neutral")],
    ),
    "gauge_block_ceramic": (
        "calibration",
        "neutral",
        [("top face", "large", "neutral"), ("edges", "small", "neutral")],
    ),
    "step_block_steel": (
        "calibration",
        "specular",
        [("step edges", "small", "specular"), ("step faces", "large", "specular")],
    ),
    "block_anodized_black": (
        "calibration",
        "dark",
        [("cavity", "small", "dark"), ("slot", "small", "dark"), ("top face", "large", "dark")],
    ),
}


def test_the_sixteen_objects_are_those_of_the_knowledge_base() -> None:
    assert [obj.id for obj in OBJECTS] == list(KB_OBJECTS)


@pytest.mark.parametrize("object_id", list(KB_OBJECTS))
def test_every_knowledge_base_target_is_kept_as_written(object_id: str) -> None:
    category, surface, targets = KB_OBJECTS[object_id]
    obj = get_object(object_id)
    assert (obj.category.value, obj.default_surface.value) == (category, surface)
    for name, size, target_surface in targets:
        target = obj.target(name)
        assert (target.name, target.size.value, target.surface.value) == (
            name,
            size,
            target_surface,
        )
    assert len(obj.targets) > len(targets), "each object gains at least one realistic target"


@pytest.mark.parametrize("object_id", list(KB_OBJECTS))
def test_generic_targets_are_large_with_the_default_surface(object_id: str) -> None:
    obj = get_object(object_id)
    for name in GENERIC_TARGET_NAMES:
        target = obj.target(name)
        assert (target.size, target.surface) == (Size.LARGE, obj.default_surface)


def test_target_lookup_ignores_case_and_refuses_unknown_regions() -> None:
    assert get_object("pcb_black_dense").target("bga FOOTPRINT").name == "BGA footprint"
    with pytest.raises(KeyError, match="wrench_chrome"):
        get_object("wrench_chrome").target("solder joints")
    with pytest.raises(KeyError, match="known"):
        get_object("teapot")


def test_shared_target_names_keep_their_size_but_not_always_their_surface() -> None:
    sizes: dict[str, set[Size]] = {}
    for obj in OBJECTS:
        for target in obj.targets:
            sizes.setdefault(target.name, set()).add(target.size)
    assert all(len(found) == 1 for found in sizes.values()), sizes
    handles = {obj.id: obj.target("handle").surface for obj in objects_with_target("handle")}
    assert handles == {"wrench_chrome": Surface.SPECULAR, "screwdriver_steel": Surface.NEUTRAL}
    faces = {obj.id: obj.target("top face").surface for obj in objects_with_target("top face")}
    assert faces == {"gauge_block_ceramic": Surface.NEUTRAL, "block_anodized_black": Surface.DARK}


def test_vocabulary_lookups() -> None:
    assert objects_with_target("no such region") == ()
    assert objects_with_target("Whole Object") == OBJECTS
    assert is_generic_target(" outer contour") and not is_generic_target("screen")
    names = specific_target_names()
    assert len(names) == len(set(names))
    assert "solder joints" in names and "whole object" not in names
    assert [obj.id for obj in objects_with_target("solder joints")] == ["pcb_green", "pcb_blue"]


def test_spoken_names_never_occur_inside_a_target_name() -> None:
    regions = [name.casefold() for name in specific_target_names() + GENERIC_TARGET_NAMES]
    for obj in OBJECTS:
        for spoken in obj.spoken_names:
            assert not any(spoken.casefold() in region for region in regions), spoken


def test_slots_follow_the_taxonomy() -> None:
    slots = Slots.for_task(Task.METROLOGY, "leads")
    assert (slots.coverage, slots.detail) == (Coverage.LOCAL, Detail.PRECISE)
    assert Slots.from_dict(slots.as_dict()) == slots
    with pytest.raises(ValueError, match="metrology"):
        Slots(Task.METROLOGY, Coverage.GLOBAL, "leads", Detail.PRECISE)
    with pytest.raises(ValueError):
        Slots.from_dict(
            {"task": "sightseeing", "coverage": "local", "target": "x", "detail": "fine"}
        )
    with pytest.raises(ValueError, match="target"):
        Slots.for_task(Task.GLOBAL_OUTLINE, "  ")


P = (
    "sampling_frequency",
    "measurement_range_x",
    "exposure_time",
    "cmos_dynamic_range",
    "light_intensity",
)

# (object, task, target) -> (sampling, range, exposure, cmos, light), from the rules table.
RULE_CASES = [
    ("wrench_chrome", Task.GLOBAL_OUTLINE, "whole object", (100, "full", 60, 5, "low")),
    ("pcb_green", Task.LOCAL_DETAIL, "solder joints", (1000, "quarter", 120, 9, "normal")),
    ("caliper_aluminium", Task.LOCAL_DETAIL, "scale markings", (1000, "quarter", 240, 1, "normal")),
    ("gauge_block_ceramic", Task.GLOBAL_DETAIL, "whole object", (1000, "full", 240, 1, "normal")),
    ("gauge_block_ceramic", Task.LOCAL_OUTLINE, "top face", (100, "half", 120, 1, "normal")),
    ("gauge_block_ceramic", Task.METROLOGY, "top face", (500, "half", 120, 5, "normal")),
    ("pcb_green", Task.REGISTRATION, "whole object", (500, "full", 120, 9, "normal")),
    ("ic_bga", Task.METROLOGY, "solder balls", (500, "quarter", 60, 9, "low")),
    ("block_anodized_black", Task.GLOBAL_DETAIL, "whole object", (1000, "full", 240, 5, "high")),
    ("pliers_black", Task.METROLOGY, "cutting edge", (500, "quarter", 240, 9, "high")),
    ("phone_glossy", Task.LOCAL_OUTLINE, "charging port", (100, "quarter", 240, 5, "high")),
    ("phone_matte", Task.LOCAL_OUTLINE, "back cover", (100, "half", 120, 1, "normal")),
    ("phone_matte", Task.LOCAL_DETAIL, "camera bump", (1000, "quarter", 60, 5, "low")),
    ("step_block_steel", Task.REGISTRATION, "step faces", (500, "full", 60, 9, "low")),
    ("ic_bga", Task.LOCAL_DETAIL, "substrate", (1000, "half", 240, 1, "normal")),
    ("gpu_board", Task.LOCAL_OUTLINE, "VRM area", (100, "half", 120, 9, "normal")),
    ("screwdriver_steel", Task.GLOBAL_OUTLINE, "top surface", (100, "full", 120, 9, "normal")),
    ("screwdriver_steel", Task.METROLOGY, "handle", (500, "half", 120, 5, "normal")),
    ("wrench_chrome", Task.METROLOGY, "handle", (500, "half", 60, 9, "low")),
]


@pytest.mark.parametrize(("object_id", "task", "target", "expected"), RULE_CASES)
def test_canonical_rules(
    object_id: str, task: Task, target: str, expected: tuple[object, ...]
) -> None:
    parameters = canonical_parameters(Slots.for_task(task, target), get_object(object_id))
    assert parameters == dict(zip(P, expected, strict=True))
    assert list(parameters) == list(load_profile().names)


def test_every_intent_of_the_world_has_a_valid_configuration() -> None:
    profile = load_profile()
    seen = set()
    for obj, task in itertools.product(OBJECTS, Task):
        for name in obj.vocabulary:
            if task.coverage is Coverage.LOCAL and name == "whole object":
                continue
            parameters = canonical_parameters(Slots.for_task(task, name), obj)
            profile.encode(parameters)
            assert all(type(value) in (int, str) for value in parameters.values())
            seen.add(tuple(parameters.values()))
    # 3 detail levels x 3 X ranges x 4 surfaces: every combination of the rules is reachable.
    assert len(seen) == 36


def test_an_unknown_target_has_no_parameters() -> None:
    with pytest.raises(KeyError):
        canonical_parameters(Slots.for_task(Task.METROLOGY, "jaw"), get_object("caliper_aluminium"))
