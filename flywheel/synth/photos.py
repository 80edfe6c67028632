"""Pre-scan photos: one object instance on its table, in 27 views.

A view is a placement in the frame, an in-plane rotation and a lighting. An :class:`Instance`
holds what the views of one key share (the drawn object, the table and rooms, the exact pose
of each placement and rotation), so the three lightings of one pose show the same scene and
only the light differs. Rendering a view is vectorised over the object's bounding box:
diffuse light from the key light and ambient, mirror and gloss reflections of the room by the
per-pixel reflected direction, a cast shadow on the table, then exposure, sensor noise,
vignetting and a tone curve.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from io import BytesIO
from itertools import product

import numpy as np
import numpy.typing as npt
from PIL import Image

from flywheel.knowledge import ObjectSpec
from flywheel.synth.canvas import Texture
from flywheel.synth.drawings import draw_object
from flywheel.synth.scene import (
    FRAME_HEIGHT,
    FRAME_WIDTH,
    NOISE_MARGIN,
    TONE_RANGE,
    TONE_STEPS,
    VIEW_VECTORS,
    Illumination,
    Lighting,
    Stage,
    box_blur,
    build_stage,
    reflected_index,
)
from scanhd.arrays import BoolArray, FloatArray

POSITIONS: Mapping[str, tuple[float, float]] = {
    "center": (0.5, 0.5),
    "left": (0.36, 0.43),
    "right": (0.64, 0.57),
}
"""Nominal object centre as fractions of the frame width and height."""

ROTATIONS: Mapping[str, float] = {"rot000": 0.0, "rot040": 40.0, "rot115": 115.0}
"""Nominal in-plane rotation in degrees."""

_FRAME_MARGIN = 6.0
_SHADOW_SCALE = 4


@dataclass(frozen=True)
class View:
    """Where the object lies, how it is turned and how the room is lit."""

    position: str
    rotation: str
    lighting: Lighting

    @property
    def name(self) -> str:
        """A file-name-safe label, unique among the 27 views."""
        return f"{self.position}-{self.rotation}-{self.lighting.value}"


VIEWS: tuple[View, ...] = tuple(
    View(position, rotation, lighting)
    for position, rotation, lighting in product(POSITIONS, ROTATIONS, Lighting)
)


@dataclass(frozen=True)
class Pose:
    """The exact placement of one instance for one position and rotation."""

    x: float
    y: float
    angle: float
    """Radians."""


@dataclass(frozen=True)
class Instance:
    """What the 27 views of one key share."""

    texture: Texture
    stage: Stage
    poses: Mapping[tuple[str, str], Pose]


def prepare_instance(obj: ObjectSpec, rng: np.random.Generator) -> Instance:
    """Draw one instance of ``obj`` (its own tint, wear and proportions) on its own table."""
    texture = draw_object(obj, rng)
    stage = build_stage(rng)
    width, height = texture.size
    poses = {}
    for position, rotation in product(POSITIONS, ROTATIONS):
        angle = np.radians(ROTATIONS[rotation] + rng.uniform(-6.0, 6.0))
        reach_x, reach_y = _reach(width, height, angle)
        fx, fy = POSITIONS[position]
        x = fx * FRAME_WIDTH + rng.uniform(-18.0, 18.0)
        y = fy * FRAME_HEIGHT + rng.uniform(-14.0, 14.0)
        poses[(position, rotation)] = Pose(
            x=_clamp(x, reach_x + _FRAME_MARGIN, FRAME_WIDTH - reach_x - _FRAME_MARGIN),
            y=_clamp(y, reach_y + _FRAME_MARGIN, FRAME_HEIGHT - reach_y - _FRAME_MARGIN),
            angle=float(angle),
        )
    return Instance(texture=texture, stage=stage, poses=poses)


def render_photo(instance: Instance, view: View, rng: np.random.Generator) -> npt.NDArray[np.uint8]:
    """The (480, 640, 3) RGB photo of ``instance`` in ``view``; ``rng`` draws the sensor noise."""
    geometry = _pose_geometry(instance.texture, instance.poses[(view.position, view.rotation)])
    return _shade(instance, geometry, view.lighting, rng)


def render_views(
    instance: Instance, noise_seed: Sequence[int]
) -> Iterator[tuple[View, npt.NDArray[np.uint8]]]:
    """All 27 views of ``instance`` in :data:`VIEWS` order.

    The sensor noise of view ``i`` is drawn from a generator seeded with ``(*noise_seed, i)``.
    The geometry of each pose is computed once and lit three times.
    """
    geometry: _Geometry | None = None
    for index, view in enumerate(VIEWS):
        pose = instance.poses[(view.position, view.rotation)]
        if geometry is None or geometry.pose is not pose:
            geometry = _pose_geometry(instance.texture, pose)
        rng = np.random.default_rng([*noise_seed, index])
        yield view, _shade(instance, geometry, view.lighting, rng)


def object_mask(instance: Instance, position: str, rotation: str) -> BoolArray:
    """Pixels of the (480, 640) frame that the object covers in this pose, whatever the light.

    Lets an appearance check compare the object's pixels with the table's.
    """
    geometry = _pose_geometry(instance.texture, instance.poses[(position, rotation)])
    x0, y0, x1, y1 = geometry.box
    mask = np.zeros((FRAME_HEIGHT, FRAME_WIDTH), np.bool_)
    mask[y0:y1, x0:x1] = geometry.cover[..., 0] > 0.5
    return mask


def encode_jpeg(photo: npt.NDArray[np.uint8], quality: int = 90) -> bytes:
    """The photo as JPEG bytes (baseline, no metadata, so equal pixels give equal bytes)."""
    buffer = BytesIO()
    Image.fromarray(photo, "RGB").save(buffer, "JPEG", quality=quality)
    return buffer.getvalue()


@dataclass(frozen=True)
class _Geometry:
    """What a pose fixes, whatever the light: the object's pixels and how they face."""

    pose: Pose
    box: tuple[int, int, int, int]
    cover: FloatArray
    albedo: FloatArray
    mirror: FloatArray
    gloss: FloatArray
    nx: FloatArray
    ny: FloatArray
    nz: FloatArray
    reflection: npt.NDArray[np.intp]
    """Flat environment-map index of each pixel's mirror direction."""


def _reach(width: int, height: int, angle: float) -> tuple[float, float]:
    cos, sin = abs(np.cos(angle)), abs(np.sin(angle))
    return (cos * width + sin * height) / 2, (sin * width + cos * height) / 2


def _clamp(value: float, low: float, high: float) -> float:
    """``value`` within [low, high]; the middle when the object is too big for the window."""
    return float((low + high) / 2 if low > high else min(max(value, low), high))


def _bounding_box(texture: Texture, pose: Pose) -> tuple[int, int, int, int]:
    reach_x, reach_y = _reach(*texture.size, pose.angle)
    x0 = max(int(np.floor(pose.x - reach_x)) - 1, 0)
    y0 = max(int(np.floor(pose.y - reach_y)) - 1, 0)
    x1 = min(int(np.ceil(pose.x + reach_x)) + 1, FRAME_WIDTH)
    y1 = min(int(np.ceil(pose.y + reach_y)) + 1, FRAME_HEIGHT)
    return x0, y0, x1, y1


def _affine(
    texture: Texture, pose: Pose, origin: tuple[float, float], scale: float = 1.0
) -> tuple[float, float, float, float, float, float]:
    """PIL affine data mapping output pixels (offset by ``origin``) to texture pixels."""
    width, height = texture.size
    cos, sin = float(np.cos(pose.angle)), float(np.sin(pose.angle))
    ox, oy = origin[0] - pose.x, origin[1] - pose.y
    return (
        cos * scale,
        sin * scale,
        cos * ox + sin * oy + width / 2,
        -sin * scale,
        cos * scale,
        -sin * ox + cos * oy + height / 2,
    )


def _warp(
    image: Image.Image, size: tuple[int, int], data: tuple[float, ...], smooth: bool
) -> FloatArray:
    resample = Image.Resampling.BILINEAR if smooth else Image.Resampling.NEAREST
    warped = image.transform(size, Image.Transform.AFFINE, data, resample=resample)
    return np.asarray(warped, dtype=np.float32)


def _pose_geometry(texture: Texture, pose: Pose) -> _Geometry:
    """Warp the texture into the frame at ``pose`` and decode its layers."""
    x0, y0, x1, y1 = _bounding_box(texture, pose)
    size = (max(x1 - x0, 1), max(y1 - y0, 1))
    data = _affine(texture, pose, (x0 + 0.5, y0 + 0.5))
    surface = _warp(texture.surface, size, data, smooth=False)
    reflect = _warp(texture.reflect, size, data, smooth=False)
    normal = _warp(texture.normal, size, data, smooth=False)
    albedo = surface * np.float32(1 / 255.0)
    tx = (normal[..., 0] - 128.0) * np.float32(1 / 127.0)
    ty = (normal[..., 1] - 128.0) * np.float32(1 / 127.0)
    cos, sin = np.float32(np.cos(pose.angle)), np.float32(np.sin(pose.angle))
    nx = cos * tx - sin * ty
    ny = sin * tx + cos * ty
    nz = np.sqrt(np.maximum(1.0 - nx * nx - ny * ny, 0.02))
    return _Geometry(
        pose=pose,
        box=(x0, y0, x0 + size[0], y0 + size[1]),
        cover=_warp(texture.cover, size, data, smooth=True)[..., None] * np.float32(1 / 255.0),
        albedo=albedo * albedo,
        mirror=reflect[..., :3] * np.float32(1 / 255.0),
        gloss=reflect[..., 3:] * np.float32(1 / 255.0),
        nx=nx,
        ny=ny,
        nz=nz,
        reflection=reflected_index(nx, ny, nz, VIEW_VECTORS[y0 : y0 + size[1], x0 : x0 + size[0]]),
    )


def _shade(
    instance: Instance, geometry: _Geometry, lighting: Lighting, rng: np.random.Generator
) -> npt.NDArray[np.uint8]:
    """Light the posed object, lay it on the shadowed table and take the exposure."""
    light = instance.stage.illuminations[lighting]
    frame = _table_with_shadow(instance.texture, geometry.pose, light)
    x0, y0, x1, y1 = geometry.box
    region = (slice(y0, y1), slice(x0, x1))
    lx, ly, lz = (np.float32(c) for c in light.light)
    facing = np.maximum(geometry.nx * lx + geometry.ny * ly + geometry.nz * lz, 0.0)
    irradiance = light.ambient + light.key[region] * facing
    radiance = geometry.albedo * irradiance[..., None]
    radiance += geometry.mirror * np.take(light.env_sharp, geometry.reflection, axis=0)
    radiance += geometry.gloss * np.take(light.env_soft, geometry.reflection, axis=0)
    radiance *= light.response[region]
    behind = frame[region]
    behind += (radiance - behind) * geometry.cover
    return _expose(frame, instance.stage, light, rng)


def _table_with_shadow(texture: Texture, pose: Pose, light: Illumination) -> FloatArray:
    """The lit table with the object's cast shadow, computed at a quarter of the resolution."""
    small = (FRAME_WIDTH // _SHADOW_SCALE, FRAME_HEIGHT // _SHADOW_SCALE)
    shift_x, shift_y = light.shadow_shift
    length = min(texture.thickness * float(np.hypot(shift_x, shift_y)), 110.0)
    stretch = length / max(float(np.hypot(shift_x, shift_y)), 1e-6)
    origin = (-shift_x * stretch, -shift_y * stretch)
    data = _affine(texture, pose, origin, scale=_SHADOW_SCALE)
    occluder = _warp(texture.cover, small, data, smooth=True) * np.float32(1 / 255.0)
    blur = max(round((light.shadow_blur + 0.12 * length) / _SHADOW_SCALE), 1)
    shadow = box_blur(occluder, blur) * np.float32(light.shadow_depth)
    full = Image.fromarray(shadow, "F").resize(
        (FRAME_WIDTH, FRAME_HEIGHT), Image.Resampling.BILINEAR
    )
    shade = np.asarray(full, dtype=np.float32)[..., None]
    return light.table_lit - light.table_key * shade


def _tone_curve() -> npt.NDArray[np.uint8]:
    """Exposed radiance in :data:`TONE_STEPS` per unit to display values.

    A soft shoulder keeps highlights from clipping too early, gamma 2.2 maps to display, and a
    small toe keeps black materials black.
    """
    linear = np.arange(int(TONE_STEPS * TONE_RANGE) + 1, dtype=np.float64) / TONE_STEPS
    white = 1.7
    compressed = linear * (1.0 + linear / (white * white)) / (1.0 + linear)
    display = np.clip(compressed, 0.0, 1.0) ** (1 / 2.2)
    display = np.clip((display - 0.07) / 0.93, 0.0, 1.0)
    return np.rint(display * 255.0).astype(np.uint8)


_TONE = _tone_curve()


def _expose(
    radiance: FloatArray, stage: Stage, light: Illumination, rng: np.random.Generator
) -> npt.NDArray[np.uint8]:
    """Read noise from a shifted crop of the bank, then the tone curve.

    ``radiance`` already carries the exposure, white balance and vignetting, in tone-curve steps.
    """
    oy, ox = (int(v) for v in rng.integers(0, NOISE_MARGIN, 2))
    noise = stage.noise_bank[oy : oy + FRAME_HEIGHT, ox : ox + FRAME_WIDTH]
    radiance += noise * np.float32(light.noise * TONE_STEPS)
    np.clip(radiance, 0, len(_TONE) - 1, out=radiance)
    return np.take(_TONE, radiance.astype(np.uint16))
