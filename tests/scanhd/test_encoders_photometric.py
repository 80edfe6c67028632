"""The photometric descriptor: a fixed float32 vector that sees the surface, not the room light.

The test photos are rendered here: a part on a table, with one of four surfaces (specular:
dark metal with sharp highlights; neutral: matte mid albedo; dark: black; mixed: a pattern of
bright and black pads), under one of three room lights (full, dim, side gradient). The light
multiplies the linear radiance, the sensor adds noise, then the camera clips and applies gamma.
"""

from __future__ import annotations

from itertools import combinations
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from scanhd.encoders import photometric
from scanhd.encoders.photometric import FEATURE_NAMES, VERSION, PhotometricDescriptor

HEIGHT, WIDTH = 480, 640
SURFACES = ("specular", "neutral", "dark", "mixed")
LIGHTS = ("full", "dim", "side")
SCENES = 3


def _surface(kind: str, rng: np.random.Generator, h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Linear albedo ``(h, w, 3)`` and specular radiance ``(h, w)`` of the part."""
    tint = 1 + rng.normal(0, 0.08, 3)
    grain = 1 + 0.05 * rng.standard_normal((h, w, 1))
    yy, xx = np.mgrid[0:h, 0:w]
    highlights = np.zeros((h, w))
    if kind == "neutral":
        albedo = 0.45 * tint * grain
    elif kind == "dark":
        albedo = 0.05 * tint * grain
    elif kind == "specular":
        albedo = 0.18 * tint * grain
        for _ in range(int(rng.integers(4, 8))):
            cy, cx, size = rng.uniform(0, h), rng.uniform(0, w), rng.uniform(3, 8)
            spot = np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * size**2))
            highlights += rng.uniform(2, 5) * spot
        highlights += 3 * np.exp(-((yy - rng.uniform(0.2 * h, 0.8 * h)) ** 2) / 32.0)
    else:
        cell = int(rng.integers(20, 36))
        pads = ((yy // cell + xx // cell) % 2).astype(float)
        albedo = (0.06 + 0.64 * pads)[..., None] * tint * grain
    return albedo, highlights


def render(surface: str, light: str, scene: int) -> Image.Image:
    """A 640x480 photo; the same ``scene`` has the same part, table and pose in every light."""
    rng = np.random.default_rng(1000 + scene * 10 + SURFACES.index(surface))
    table = rng.uniform(0.4, 0.6) * (1 + rng.normal(0, 0.06, 3))
    albedo = np.broadcast_to(
        table * (1 + 0.03 * rng.standard_normal((HEIGHT, WIDTH, 1))), (HEIGHT, WIDTH, 3)
    ).copy()
    highlights = np.zeros((HEIGHT, WIDTH))
    h, w = int(rng.integers(180, 260)), int(rng.integers(240, 340))
    y0, x0 = int(rng.integers(60, HEIGHT - h - 60)), int(rng.integers(80, WIDTH - w - 80))
    part, shine = _surface(surface, rng, h, w)
    albedo[y0 : y0 + h, x0 : x0 + w] = part
    highlights[y0 : y0 + h, x0 : x0 + w] = shine
    if light == "full":
        lamp = np.full((HEIGHT, WIDTH), 1.0)
    elif light == "dim":
        lamp = np.full((HEIGHT, WIDTH), 0.22)
    else:
        lamp = np.broadcast_to(0.15 + 0.95 * np.linspace(0, 1, WIDTH), (HEIGHT, WIDTH))
    noise = np.random.default_rng(LIGHTS.index(light) + 17 * scene)
    radiance = (albedo + highlights[..., None]) * lamp[..., None]
    # Gain noise: a dim room needs more gain, so its photos are noisier.
    radiance += noise.normal(0, 0.004 / np.sqrt(lamp.mean()), radiance.shape)
    encoded = np.clip(radiance, 0, 1) ** (1 / 2.2)
    return Image.fromarray(np.rint(encoded * 255).astype(np.uint8))


@pytest.fixture(scope="module")
def descriptors() -> dict[tuple[str, str, int], np.ndarray]:
    describe = PhotometricDescriptor().describe
    return {
        (surface, light, scene): describe(render(surface, light, scene))
        for surface in SURFACES
        for light in LIGHTS
        for scene in range(SCENES)
    }


def test_vector_has_fixed_length_dtype_and_finite_values(descriptors) -> None:
    descriptor = PhotometricDescriptor()
    assert descriptor.dim == len(FEATURE_NAMES)
    assert 100 <= descriptor.dim <= 300
    for vector in descriptors.values():
        assert vector.shape == (descriptor.dim,)
        assert vector.dtype == np.float32
        assert np.isfinite(vector).all()


def test_feature_names_are_unique() -> None:
    assert len(set(FEATURE_NAMES)) == len(FEATURE_NAMES)


def test_same_photo_gives_identical_vector() -> None:
    photo = render("specular", "side", 0)
    first = PhotometricDescriptor().describe(photo)
    second = PhotometricDescriptor().describe(photo.copy())
    np.testing.assert_array_equal(first, second)


def test_batch_matches_single_photos() -> None:
    descriptor = PhotometricDescriptor()
    photos = [render("dark", "full", 0), render("mixed", "dim", 1)]
    batch = descriptor.describe_batch(photos)
    assert batch.shape == (2, descriptor.dim)
    np.testing.assert_array_equal(batch[1], descriptor.describe(photos[1]))
    assert descriptor.describe_batch([]).shape == (0, descriptor.dim)


@pytest.mark.parametrize("size", [(160, 120), (1000, 700), (333, 250)])
def test_any_size_is_accepted(size: tuple[int, int]) -> None:
    vector = PhotometricDescriptor().describe(render("neutral", "full", 0).resize(size))
    assert vector.shape == (PhotometricDescriptor().dim,)
    assert np.isfinite(vector).all()


@pytest.mark.parametrize("mode", ["L", "RGBA", "P"])
def test_non_rgb_modes_are_accepted(mode: str) -> None:
    vector = PhotometricDescriptor().describe(render("mixed", "full", 0).convert(mode))
    assert np.isfinite(vector).all()


def test_uniform_and_black_photos_stay_finite() -> None:
    descriptor = PhotometricDescriptor()
    for colour in [(0, 0, 0), (255, 255, 255), (120, 60, 30)]:
        vector = descriptor.describe(Image.new("RGB", (640, 480), colour))
        assert np.isfinite(vector).all()


def test_same_surface_in_other_light_is_closer_than_other_surface_in_same_light(
    descriptors,
) -> None:
    """The lighting cross-split in miniature, for every scene, surface and pair of lights."""
    keys = list(descriptors)
    matrix = np.stack([descriptors[key] for key in keys])
    standard = (matrix - matrix.mean(axis=0)) / (matrix.std(axis=0) + 1e-6)
    vectors = dict(zip(keys, standard, strict=True))
    failures = []
    for scene in range(SCENES):
        for surface in SURFACES:
            for light, other_light in combinations(LIGHTS, 2):
                for a, b in ((light, other_light), (other_light, light)):
                    anchor = vectors[(surface, a, scene)]
                    same = np.linalg.norm(anchor - vectors[(surface, b, scene)])
                    for other in SURFACES:
                        if other == surface:
                            continue
                        different = np.linalg.norm(anchor - vectors[(other, a, scene)])
                        if same >= different:
                            failures.append((scene, surface, a, b, other, same, different))
    assert not failures


def _feature(descriptors, name: str, surface: str) -> np.ndarray:
    index = FEATURE_NAMES.index(name)
    return np.array(
        [descriptors[(surface, light, scene)][index] for light in LIGHTS for scene in range(SCENES)]
    )


def test_black_part_reads_darker_than_matte_part_in_every_light(descriptors) -> None:
    dark = _feature(descriptors, "albedo_q50", "dark")
    neutral = _feature(descriptors, "albedo_q50", "neutral")
    assert (dark < neutral - 0.5).all()


def test_highlights_are_seen_on_the_specular_part_only(descriptors) -> None:
    specular = _feature(descriptors, "highlight_above_0.35", "specular")
    for matte in ("neutral", "dark"):
        assert specular.min() > 5 * _feature(descriptors, "highlight_above_0.35", matte).max()


def test_mixed_part_has_more_block_contrast_than_matte_part(descriptors) -> None:
    mixed = _feature(descriptors, "contrast_mean", "mixed")
    assert mixed.min() > 2 * _feature(descriptors, "contrast_mean", "neutral").max()


def test_box_mean_of_stacked_planes_is_the_box_mean_of_each_plane() -> None:
    """The colour planes are smoothed in one call; no plane may bleed into its neighbours."""
    planes = np.random.default_rng(0).random((3, 12, 16))
    stacked = photometric._box_mean(planes, 1)
    assert stacked.shape == planes.shape
    for plane, smoothed in zip(planes, stacked, strict=True):
        np.testing.assert_array_equal(smoothed, photometric._box_mean(plane, 1))


def _striped_part(angle: float, striped: bool, shift: tuple[int, int] = (0, 0)) -> Image.Image:
    """A grey part on a light table, striped or plain, turned by ``angle`` degrees in the frame
    and moved by ``shift`` pixels."""
    part = np.full((180, 260), 0.35)
    if striped:
        part[::24, :] = 0.05
        part[1::24, :] = 0.05
        part[2::24, :] = 0.05
    tile = Image.fromarray((part * 255).astype(np.uint8)).convert("RGBA")
    turned = tile.rotate(angle, expand=True, resample=Image.Resampling.BILINEAR)
    canvas = Image.new("RGBA", (WIDTH, HEIGHT), (190, 190, 190, 255))
    corner = ((WIDTH - turned.width) // 2 + shift[0], (HEIGHT - turned.height) // 2 + shift[1])
    canvas.alpha_composite(turned, corner)
    return canvas.convert("RGB")


def test_the_part_s_edges_are_described_whatever_its_place_and_rotation_in_the_frame() -> None:
    descriptor = PhotometricDescriptor()
    structure = [
        i
        for i, name in enumerate(FEATURE_NAMES)
        if name.startswith(("gradient_", "texture_")) and name != "gradient_level"
    ]

    def edges(angle: float, striped: bool, shift: tuple[int, int] = (0, 0)) -> np.ndarray:
        return descriptor.describe(_striped_part(angle, striped, shift))[structure]

    upright = edges(0, True)
    moved = [edges(40, True), edges(115, True), edges(0, True, (60, -40))]
    plain = edges(0, False)
    other_part = np.linalg.norm(upright - plain)
    for view in moved:
        assert np.linalg.norm(upright - view) < 0.5 * other_part


def _reference_photos() -> list[Image.Image]:
    """Every light and surface, sizes that need a resize and a reduction, grey, flat photos."""
    photos = [render(surface, light, 0) for surface in SURFACES for light in LIGHTS]
    photos += [
        render("mixed", "side", 1).resize(size) for size in [(160, 120), (333, 250), (1000, 700)]
    ]
    photos += [
        render("specular", "dim", 2).convert("L"),
        Image.new("RGB", (640, 480), (120, 60, 30)),
        Image.new("RGB", (640, 480)),
    ]
    return photos


def test_descriptor_values_are_those_its_version_was_frozen_with() -> None:
    """The answers a model gives depend on every bit of the descriptor (it was trained on cached
    ones), so a faster computation must give the same float32 values. ``data/<VERSION>.npy``
    holds them as first computed for these photos; a deliberate change bumps ``VERSION`` and
    writes a new file."""
    frozen = np.load(Path(__file__).parent / "data" / f"{VERSION}.npy")
    np.testing.assert_array_equal(
        PhotometricDescriptor().describe_batch(_reference_photos()), frozen
    )
