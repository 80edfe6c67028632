"""The generated world on disk: schema, balance, validity, determinism and safe writing."""

from __future__ import annotations

import io
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

import flywheel.synth.world as world_module
from flywheel.knowledge import (
    OBJECTS,
    Slots,
    Task,
    canonical_parameters,
    get_object,
    is_generic_target,
)
from flywheel.synth.photos import VIEWS
from flywheel.synth.world import MANIFEST, WORLD_SIZES, generate_world, plan_world
from scanhd.dataset import FIELDS
from scanhd.profile import load_profile
from tests.flywheel.conftest import SCANNER_WORDS, read_manifest

SHARED_BY_KEY = ("instruction", "parameters", "slots", "object", "category", "surface")


def by_key(records: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for record in records:
        groups[record["key"]].append(record)
    return groups


def pixels(world: Path, record: dict[str, Any]) -> np.ndarray[Any, np.dtype[np.float64]]:
    with Image.open(world / record["image"]) as image:
        return np.asarray(image.convert("L"), dtype=np.float64)


def test_manifest_lines_have_exactly_the_agreed_fields(small_records: list[dict[str, Any]]) -> None:
    assert len(small_records) == WORLD_SIZES["small"] * 27
    for record in small_records:
        assert list(record) == [*FIELDS, "size"]
        assert record["size"] in {"large", "small"}
        assert set(record["slots"]) == {"task", "coverage", "target", "detail"}
        assert all(isinstance(record[name], str) for name in set(FIELDS) - {"parameters", "slots"})
        assert record["lighting"] in {"full", "side", "dark"}
    assert len({record["id"] for record in small_records}) == len(small_records)


def test_every_key_has_its_27_views_sharing_intent_and_parameters(
    small_records: list[dict[str, Any]],
) -> None:
    groups = by_key(small_records)
    assert len(groups) == WORLD_SIZES["small"]
    for records in groups.values():
        views = {(r["position"], r["rotation"], r["lighting"]) for r in records}
        assert views == {(v.position, v.rotation, v.lighting.value) for v in VIEWS}
        for field in SHARED_BY_KEY:
            assert len({repr(r[field]) for r in records}) == 1, field


def test_parameters_are_the_canonical_ones_and_valid_under_the_profile(
    small_records: list[dict[str, Any]],
) -> None:
    profile = load_profile()
    for record in small_records:
        obj = get_object(record["object"])
        slots = Slots.from_dict(record["slots"])
        assert record["parameters"] == canonical_parameters(slots, obj)
        profile.encode(record["parameters"])
        assert record["category"] == obj.category.value
        assert record["surface"] == obj.target(slots.target).surface.value


def test_the_small_world_covers_every_object_and_task(small_records: list[dict[str, Any]]) -> None:
    assert {r["object"] for r in small_records} == {obj.id for obj in OBJECTS}
    assert {r["slots"]["task"] for r in small_records} == {task.value for task in Task}


def test_instructions_never_name_a_scanner_setting(small_records: list[dict[str, Any]]) -> None:
    for record in small_records:
        assert not SCANNER_WORDS.search(record["instruction"]), record["instruction"]


def test_images_are_640x480_jpegs_under_images(
    small_world: Path, small_records: list[dict[str, Any]]
) -> None:
    for record in small_records:
        path = Path(record["image"])
        assert not path.is_absolute() and path.parts[0] == "images" and "\\" not in record["image"]
        with Image.open(small_world / path) as image:
            assert (image.format, image.size, image.mode) == ("JPEG", (640, 480), "RGB")
    assert sum(1 for _ in (small_world / "images").rglob("*.jpg")) == len(small_records)


def test_lighting_changes_the_photo_a_lot_while_the_parameters_stay(
    small_world: Path, small_records: list[dict[str, Any]]
) -> None:
    for records in list(by_key(small_records).values())[:6]:
        poses: defaultdict[tuple[str, str], dict[str, dict[str, Any]]] = defaultdict(dict)
        for record in records:
            poses[(record["position"], record["rotation"])][record["lighting"]] = record
        for lit in poses.values():
            full, side, dark = (pixels(small_world, lit[name]) for name in ("full", "side", "dark"))
            assert np.abs(full - dark).mean() > 30
            assert np.abs(full - side).mean() > 10
            assert {repr(lit[name]["parameters"]) for name in lit} == {
                repr(lit["full"]["parameters"])
            }


def test_instances_of_one_object_differ_between_keys(
    small_world: Path, small_records: list[dict[str, Any]]
) -> None:
    keys_of = defaultdict(set)
    for record in small_records:
        keys_of[record["object"]].add(record["key"])
    repeated = [obj for obj, keys in keys_of.items() if len(keys) > 1]
    assert repeated, "the small world has at least one object with two keys"
    for obj in repeated:
        first, second = sorted(keys_of[obj])[:2]
        view = ("center", "rot000", "full")
        a, b = (
            next(
                r
                for r in small_records
                if r["key"] == key and (r["position"], r["rotation"], r["lighting"]) == view
            )
            for key in (first, second)
        )
        assert np.abs(pixels(small_world, a) - pixels(small_world, b)).mean() > 5


def test_a_smaller_world_is_a_byte_identical_prefix_whatever_the_workers(
    small_world: Path, small_records: list[dict[str, Any]], tmp_path: Path
) -> None:
    prefix = generate_world(tmp_path / "three", size=3, progress=False, workers=1)
    lines = (prefix / MANIFEST).read_bytes().splitlines()
    assert lines == (small_world / MANIFEST).read_bytes().splitlines()[: 3 * 27]
    for record in read_manifest(prefix):
        assert (prefix / record["image"]).read_bytes() == (
            small_world / record["image"]
        ).read_bytes()


def test_another_seed_gives_another_world(small_world: Path, tmp_path: Path) -> None:
    other = generate_world(tmp_path / "seed1", seed=1, size=1, progress=False, workers=1)
    theirs = (other / MANIFEST).read_bytes().splitlines()
    ours = (small_world / MANIFEST).read_bytes().splitlines()[: len(theirs)]
    assert theirs != ours
    for record in read_manifest(other):
        same_place = small_world / record["image"]
        assert same_place.read_bytes() != (other / record["image"]).read_bytes()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_default_world_is_balanced(seed: int) -> None:
    plans = plan_world(seed, WORLD_SIZES["default"])
    assert len(plans) * 27 >= 5000
    assert set(Counter(p.obj.id for p in plans).values()) == {12}
    assert set(Counter(p.slots.task for p in plans).values()) == {32}
    assert set(Counter((p.obj.id, p.slots.task) for p in plans).values()) == {2}
    generic = sum(is_generic_target(p.slots.target) for p in plans) / len(plans)
    unnamed = sum(not p.names_object for p in plans) / len(plans)
    either = sum(is_generic_target(p.slots.target) or not p.names_object for p in plans) / len(
        plans
    )
    # Many instructions leave the surface to the photo, many name an object-specific target.
    assert 0.35 < generic < 0.55 and 0.4 < unnamed < 0.6 and 0.5 <= either <= 0.7
    for plan in plans:
        named = any(
            name.casefold() in plan.instruction.casefold() for name in plan.obj.spoken_names
        )
        assert named == plan.names_object, plan.instruction
    assert len({p.instruction for p in plans}) > 0.95 * len(plans)


def test_the_plan_is_deterministic() -> None:
    assert plan_world(4, 40) == plan_world(4, 40)
    assert plan_world(4, 40)[:10] == plan_world(4, 10)


def test_existing_output_is_refused_and_left_alone(tmp_path: Path) -> None:
    target = tmp_path / "taken"
    target.mkdir()
    (target / "notes.txt").write_text("keep me")
    with pytest.raises(FileExistsError, match="overwrite"):
        generate_world(target, size=1, progress=False, workers=1)
    assert (target / "notes.txt").read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


def test_overwrite_replaces_and_an_empty_directory_is_used(tmp_path: Path) -> None:
    target = tmp_path / "world"
    target.mkdir()
    generate_world(target, size=1, progress=False, workers=1)
    (target / "stale.txt").write_text("old")
    generate_world(target, size=1, progress=False, workers=1, overwrite=True)
    assert not (target / "stale.txt").exists()
    assert len(read_manifest(target)) == 27
    assert sorted(p.name for p in tmp_path.iterdir()) == ["world"]


def test_a_failure_leaves_no_output_and_no_staging(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = 0

    def failing_encode(photo: np.ndarray[Any, Any], quality: int = 90) -> bytes:
        nonlocal calls
        calls += 1
        if calls > 30:
            raise OSError("disk full")
        buffer = io.BytesIO()
        Image.fromarray(photo).save(buffer, "JPEG", quality=quality)
        return buffer.getvalue()

    monkeypatch.setattr(world_module, "encode_jpeg", failing_encode)
    with pytest.raises(OSError, match="disk full"):
        generate_world(tmp_path / "world", size=2, progress=False, workers=1)
    assert calls == 31
    assert list(tmp_path.iterdir()) == []


def test_sizes_and_seeds_are_checked(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="size"):
        generate_world(tmp_path / "w", size="huge", progress=False)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="keys"):
        generate_world(tmp_path / "w", size=0, progress=False)
    with pytest.raises(ValueError, match="seed"):
        generate_world(tmp_path / "w", seed=-1, size=1, progress=False)
    assert not (tmp_path / "w").exists()
