"""Pre-scan photos: the right size, the surface visible through every lighting, varied."""

from __future__ import annotations

from functools import cache

import numpy as np
import numpy.typing as npt
import pytest

from flywheel.knowledge import OBJECTS, Surface, get_object
from flywheel.synth.photos import (
    POSITIONS,
    ROTATIONS,
    VIEWS,
    Instance,
    View,
    encode_jpeg,
    object_mask,
    prepare_instance,
    render_photo,
    render_views,
)
from flywheel.synth.scene import Lighting
from scanhd.images import decode_image


@cache
def instance_of(object_id: str, seed: int = 0) -> Instance:
    """One instance per object and seed, shared by the tests (drawing one is the slow part)."""
    return prepare_instance(get_object(object_id), np.random.default_rng([seed, 99]))


def photo(
    instance: Instance, position: str, rotation: str, lighting: Lighting
) -> npt.NDArray[np.uint8]:
    return render_photo(instance, View(position, rotation, lighting), np.random.default_rng(0))


def grey(image: npt.NDArray[np.uint8]) -> npt.NDArray[np.float64]:
    luminance: npt.NDArray[np.float64] = image.astype(np.float64).mean(axis=2)
    return luminance


def test_views_are_three_positions_rotations_and_lightings() -> None:
    assert len(VIEWS) == 27 == len(set(VIEWS))
    assert {view.lighting for view in VIEWS} == set(Lighting)
    assert len({view.name for view in VIEWS}) == 27


@pytest.mark.parametrize("object_id", [obj.id for obj in OBJECTS])
def test_every_object_renders_a_640x480_photo_inside_the_frame_in_every_pose(
    object_id: str,
) -> None:
    instance = instance_of(object_id)
    image = photo(instance, "left", "rot115", Lighting.FULL)
    assert image.shape == (480, 640, 3) and image.dtype == np.uint8
    for position in POSITIONS:
        for rotation in ROTATIONS:
            mask = object_mask(instance, position, rotation)
            assert 0.01 < mask.mean() < 0.6
            assert not (mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def test_lighting_changes_the_photo_a_lot_and_the_pose_stays() -> None:
    instance = instance_of("pcb_green")
    full, side, dark = (photo(instance, "center", "rot040", light) for light in Lighting)
    assert np.abs(grey(full) - grey(dark)).mean() > 40
    assert np.abs(grey(full) - grey(side)).mean() > 15
    assert grey(dark).mean() < 0.5 * grey(full).mean()
    assert grey(dark)[object_mask(instance, "center", "rot040")].std() > 2


def test_side_light_falls_off_across_the_frame() -> None:
    image = grey(photo(instance_of("gauge_block_ceramic"), "center", "rot000", Lighting.SIDE))
    left, right = image[:, :80].mean(), image[:, -80:].mean()
    assert max(left, right) > 1.8 * min(left, right)


def ratios(instance: Instance, lighting: Lighting) -> tuple[float, float]:
    """Object/table median brightness, and the object's highlight over its median."""
    mask = object_mask(instance, "center", "rot000")
    image = grey(photo(instance, "center", "rot000", lighting))
    body = np.median(image[mask])
    return float(body / np.median(image[~mask])), float(np.percentile(image[mask], 99.5) / body)


@pytest.mark.parametrize("lighting", list(Lighting))
def test_the_surface_class_shows_through_every_lighting(lighting: Lighting) -> None:
    """Black stays below the table, matte stays above it and flat, mirrors keep highlights."""
    by_class = {
        Surface.DARK: ("pliers_black", "block_anodized_black", "pcb_black_dense"),
        Surface.NEUTRAL: ("gauge_block_ceramic", "caliper_aluminium"),
        Surface.SPECULAR: ("wrench_chrome", "phone_glossy", "gpu_heatsink", "step_block_steel"),
    }
    for object_id in by_class[Surface.DARK]:
        assert ratios(instance_of(object_id), lighting)[0] < 0.7, object_id
    for object_id in by_class[Surface.NEUTRAL]:
        body, highlight = ratios(instance_of(object_id), lighting)
        assert body > 1.1 and highlight < 3.0, object_id
    for object_id in by_class[Surface.SPECULAR]:
        assert ratios(instance_of(object_id), lighting)[1] > 1.9, object_id


def test_instances_of_one_object_differ() -> None:
    first, second = instance_of("wrench_chrome", 0), instance_of("wrench_chrome", 1)
    assert first.texture.size != second.texture.size or not np.array_equal(
        np.asarray(first.texture.surface), np.asarray(second.texture.surface)
    )
    a, b = (photo(x, "center", "rot000", Lighting.FULL) for x in (first, second))
    assert np.abs(grey(a) - grey(b)).mean() > 5


def test_rendering_is_deterministic_and_noise_differs_between_views() -> None:
    instance = instance_of("ic_qfp")
    first = dict(render_views(instance, (3, 4)))
    redrawn = prepare_instance(get_object("ic_qfp"), np.random.default_rng([0, 99]))
    again = dict(render_views(redrawn, (3, 4)))
    assert list(first) == list(VIEWS)
    assert all(np.array_equal(first[view], again[view]) for view in VIEWS)
    dark = View("center", "rot000", Lighting.DARK)
    assert np.array_equal(
        first[dark], render_photo(instance, dark, np.random.default_rng([3, 4, VIEWS.index(dark)]))
    )
    other = dict(render_views(instance, (3, 5)))
    assert not np.array_equal(first[dark], other[dark])


def test_jpeg_photos_decode_as_640x480_rgb() -> None:
    data = encode_jpeg(photo(instance_of("gpu_board"), "right", "rot040", Lighting.SIDE))
    assert data[:2] == b"\xff\xd8"
    image = decode_image(data)
    assert image.size == (640, 480) and image.mode == "RGB"
