"""The tabletop, the room and its three lightings, as seen by the wrist camera.

The camera looks straight down on a table inside black curtains. What a mirror-like surface
shows is the room reflected: an environment map indexed by the reflected direction, holding
LED panels, the curtains and the robot arm above the object. The three lightings change the
room (panels, a low side light or a dim lamp), the light falling on the table, the shadows
and the camera's noise; they never change the object, so its surface class stays readable:
a mirror still shows sharp highlights, black stays black against the table.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import numpy.typing as npt
from PIL import Image

from scanhd.arrays import FloatArray

FRAME_WIDTH, FRAME_HEIGHT = 640, 480
FOCAL_PX = 560.0
ENV_SIZE = 768
"""Side of the environment maps the renderer looks reflections up in."""
_ROOM_SIZE = ENV_SIZE // 2
"""Side at which rooms are drawn before being smoothly doubled to ``ENV_SIZE``."""
_SOFT_SIZE = 96
NOISE_MARGIN = 24
TONE_STEPS = 2000.0
"""Tone-curve entries per unit of exposed linear radiance."""
TONE_RANGE = 2.0
"""Exposed radiance beyond which the tone curve is flat white."""


class Lighting(StrEnum):
    """Room light while the pre-scan photo is taken."""

    FULL = "full"
    SIDE = "side"
    DARK = "dark"


@dataclass(frozen=True)
class Illumination:
    """Everything one lighting contributes to a photo of one instance's table."""

    env_sharp: FloatArray
    """Room radiance by reflected direction, flattened to (ENV_SIZE**2, 3) for gathers."""
    env_soft: FloatArray
    """The same room blurred, for glossy (not mirror) reflection."""
    light: FloatArray
    """Unit vector towards the key light (x right, y down, z up to the camera)."""
    key: FloatArray
    """Key-light irradiance over the frame (H, W): strength times the side fall-off."""
    ambient: float
    response: FloatArray
    """Exposure x white balance x vignetting, in tone-curve steps (H, W, 3)."""
    table_lit: FloatArray
    """The bare table as the camera records it (H, W, 3), ``response`` applied."""
    table_key: FloatArray
    """The part of ``table_lit`` that a shadow removes (H, W, 3)."""
    shadow_shift: tuple[float, float]
    """Shadow displacement per pixel of object thickness."""
    shadow_blur: float
    shadow_depth: float
    noise: float
    """Sensor read noise (linear units) added after the exposure."""


@dataclass(frozen=True)
class Stage:
    """The table and room of one instance under each lighting, plus its noise bank."""

    illuminations: Mapping[Lighting, Illumination]
    noise_bank: FloatArray
    """Unit Gaussian noise a little larger than the frame; views take shifted crops."""


def _frame_grid() -> tuple[FloatArray, FloatArray]:
    xs = np.arange(FRAME_WIDTH, dtype=np.float32)
    ys = np.arange(FRAME_HEIGHT, dtype=np.float32)
    return np.meshgrid(xs, ys)


_GRID_X, _GRID_Y = _frame_grid()


def _view_vectors() -> FloatArray:
    """Unit vectors from each table point towards the camera's centre of projection."""
    vx = (FRAME_WIDTH / 2 - _GRID_X) / FOCAL_PX
    vy = (FRAME_HEIGHT / 2 - _GRID_Y) / FOCAL_PX
    norm = np.sqrt(vx * vx + vy * vy + 1.0)
    return np.dstack([vx / norm, vy / norm, 1.0 / norm]).astype(np.float32)


VIEW_VECTORS = _view_vectors()
_VIGNETTE = (
    1.0
    - 0.28
    * (
        ((_GRID_X - FRAME_WIDTH / 2) / (FRAME_WIDTH / 2)) ** 2
        + ((_GRID_Y - FRAME_HEIGHT / 2) / (FRAME_WIDTH / 2)) ** 2
    )
).astype(np.float32)


def box_blur(values: FloatArray, radius: int, passes: int = 2) -> FloatArray:
    """Blur over the first two axes with repeated box filters (edges held)."""
    if radius < 1:
        return values
    out = values
    for axis in (0, 1):
        for _ in range(passes):
            pad = [(0, 0)] * out.ndim
            pad[axis] = (radius + 1, radius)
            padded = np.pad(out, pad, mode="edge")
            summed = np.cumsum(padded, axis=axis, dtype=np.float32)
            upper = np.take(summed, np.arange(2 * radius + 1, summed.shape[axis]), axis=axis)
            lower = np.take(summed, np.arange(0, summed.shape[axis] - 2 * radius - 1), axis=axis)
            out = (upper - lower) / np.float32(2 * radius + 1)
    return out.astype(np.float32)


def smooth_noise(
    rng: np.random.Generator, shape: tuple[int, int], cells: tuple[int, int]
) -> FloatArray:
    """Zero-mean, unit-ish noise of ``shape`` that varies over about ``cells`` cells."""
    coarse = rng.standard_normal((cells[1] + 1, cells[0] + 1)).astype(np.float32)
    image = Image.fromarray(coarse, "F").resize((shape[1], shape[0]), Image.Resampling.BICUBIC)
    return np.asarray(image, dtype=np.float32)


def _env_axes() -> tuple[FloatArray, FloatArray]:
    axis = np.linspace(-1.0, 1.0, _ROOM_SIZE, dtype=np.float32)
    rx, ry = np.meshgrid(axis, axis)
    return rx, ry


_ENV_X, _ENV_Y = _env_axes()
_ROOM_PIXEL = np.float32(2.0 / (_ROOM_SIZE - 1))


def _double(env: FloatArray) -> FloatArray:
    """``env`` at twice the size, new pixels linearly interpolated between their neighbours."""
    size = env.shape[0]
    out = np.empty((2 * size, 2 * size, 3), np.float32)
    out[0::2, 0::2] = env
    out[0::2, 1:-1:2] = (env[:, :-1] + env[:, 1:]) * np.float32(0.5)
    out[0::2, -1] = env[:, -1]
    out[1:-1:2] = (out[0:-2:2] + out[2::2]) * np.float32(0.5)
    out[-1] = out[-2]
    return out


def _soften(env: FloatArray) -> FloatArray:
    """The room as a glossy surface sees it: averaged down, blurred, enlarged back.

    After one smooth doubling the rest of the enlargement repeats pixels; the map is smooth
    enough by then that the steps are finer than a photo pixel.
    """
    step = _ROOM_SIZE // _SOFT_SIZE
    small = env.reshape(_SOFT_SIZE, step, _SOFT_SIZE, step, 3).mean(axis=(1, 3), dtype=np.float32)
    smooth = _double(box_blur(small, 3))
    repeat = ENV_SIZE // smooth.shape[0]
    return np.repeat(np.repeat(smooth, repeat, axis=0), repeat, axis=1)


def _room(rng: np.random.Generator, curtain: float) -> FloatArray:
    """Black curtains with folds around a slightly lighter ceiling."""
    radius = np.hypot(_ENV_X, _ENV_Y)
    turns = rng.integers(11, 17)
    folds = 1.0 + 0.55 * np.sin(np.arctan2(_ENV_Y, _ENV_X) * turns + rng.uniform(0, 6.3))
    wall = curtain * folds * (1.0 + 0.3 * smooth_noise(rng, radius.shape, (6, 6)))
    room = np.where(radius < 0.55, np.float32(curtain * 1.6), wall).astype(np.float32)
    return np.repeat(room[..., None], 3, axis=2)


def _coverage(inside_by: FloatArray) -> FloatArray:
    """Anti-aliased coverage (H, W, 1) from how far inside a shape each room pixel lies."""
    coverage: FloatArray = np.clip(inside_by / _ROOM_PIXEL + 0.5, 0.0, 1.0)[..., None]
    return coverage


def _paint(env: FloatArray, coverage: FloatArray, radiance: FloatArray | np.float32) -> None:
    env += (radiance - env) * coverage


def _robot(env: FloatArray, rng: np.random.Generator, curtain: float) -> None:
    """The wrist camera straight above and the arm reaching out: dark, in front of any light."""
    angle = rng.uniform(0, 2 * np.pi)
    ax, ay = np.cos(angle), np.sin(angle)
    along = np.clip(_ENV_X * ax + _ENV_Y * ay, 0.0, 0.75)
    off_arm = np.hypot(_ENV_X - along * ax, _ENV_Y - along * ay)
    inside_by = np.maximum(0.045 - off_arm, 0.06 - np.hypot(_ENV_X, _ENV_Y))
    _paint(env, _coverage(inside_by), np.float32(curtain * 0.15))


def _panel(
    env: FloatArray, centre: tuple[float, float], half: tuple[float, float], glow: FloatArray
) -> None:
    """Add a rectangular light source (its radiance per channel) to an environment map."""
    inside_by = np.minimum(
        half[0] - np.abs(_ENV_X - centre[0]), half[1] - np.abs(_ENV_Y - centre[1])
    )
    _paint(env, _coverage(inside_by), glow)


def _unit(x: float, y: float, z: float) -> FloatArray:
    vector = np.array([x, y, z], np.float32)
    return vector / np.float32(np.linalg.norm(vector))


@dataclass(frozen=True)
class _Room:
    """One lighting of the room, before it meets the instance's table."""

    env: FloatArray
    light: FloatArray
    key: FloatArray
    ambient: float
    shadow_blur: float
    shadow_depth: float
    tint: tuple[float, float, float]
    """Colour cast of the room's light as the camera's white balance leaves it."""
    noise: float


def _full_room(rng: np.random.Generator) -> _Room:
    """Bright, even light: a large LED panel and a fill panel overhead, soft short shadows."""
    curtain = float(rng.uniform(0.05, 0.08))
    env = _room(rng, curtain)
    main = (float(rng.uniform(-0.12, 0.12)), float(rng.uniform(-0.12, 0.02)))
    _panel(env, main, (0.17, 0.09), np.array([5.0, 5.0, 4.8], np.float32))
    fill = (float(rng.uniform(0.1, 0.3) * rng.choice([-1, 1])), float(rng.uniform(0.08, 0.22)))
    _panel(env, fill, (0.09, 0.06), np.array([3.4, 3.4, 3.5], np.float32))
    _robot(env, rng, curtain)
    light = _unit(main[0] * 0.6 + fill[0] * 0.4, main[1] * 0.6 + fill[1] * 0.4, 1.6)
    key = np.full((FRAME_HEIGHT, FRAME_WIDTH), rng.uniform(0.62, 0.72), np.float32)
    return _Room(
        env=env,
        light=light,
        key=key,
        ambient=float(rng.uniform(0.42, 0.5)),
        shadow_blur=9.0,
        shadow_depth=0.45,
        tint=(1.0, 1.0, 1.0),
        noise=0.003,
    )


def _side_room(rng: np.random.Generator) -> _Room:
    """One low light from the left or right: fall-off across the frame, long shadows."""
    side = -1.0 if rng.random() < 0.5 else 1.0
    curtain = float(rng.uniform(0.012, 0.02))
    env = _room(rng, curtain)
    height = float(rng.uniform(-0.2, 0.2))
    spill = np.exp(-3.2 * np.hypot(_ENV_X - side * 0.84, (_ENV_Y - height) * 0.6)) * 1.6
    env += spill[..., None].astype(np.float32)
    _panel(env, (side * 0.8, height), (0.17, 0.36), np.array([9.0, 8.8, 8.4], np.float32))
    _robot(env, rng, curtain)
    light = _unit(side * 0.84, height, float(rng.uniform(0.3, 0.4)))
    distance = (_GRID_X / FRAME_WIDTH) if side < 0 else (1.0 - _GRID_X / FRAME_WIDTH)
    key = (float(rng.uniform(1.7, 2.0)) * np.exp(-2.1 * distance)).astype(np.float32)
    return _Room(
        env=env,
        light=light,
        key=key,
        ambient=float(rng.uniform(0.05, 0.07)),
        shadow_blur=3.0,
        shadow_depth=0.92,
        tint=(1.0, 1.0, 1.0),
        noise=0.0045,
    )


def _dark_room(rng: np.random.Generator) -> _Room:
    """A dim room: a small lamp and a monitor's glow, so the photo is dark and noisy."""
    curtain = float(rng.uniform(0.006, 0.01))
    env = _room(rng, curtain)
    angle, reach = rng.uniform(0, 2 * np.pi), rng.uniform(0.1, 0.3)
    lamp = (float(np.cos(angle) * reach), float(np.sin(angle) * reach))
    _panel(env, lamp, (0.06, 0.06), np.array([2.6, 2.2, 1.7], np.float32))
    screen = (float(rng.uniform(-0.5, 0.5)), float(rng.uniform(0.45, 0.6)) * rng.choice([-1, 1]))
    _panel(env, screen, (0.2, 0.08), np.array([0.1, 0.13, 0.2], np.float32))
    _robot(env, rng, curtain)
    light = _unit(lamp[0], lamp[1], 0.9)
    key = np.full((FRAME_HEIGHT, FRAME_WIDTH), rng.uniform(0.08, 0.11), np.float32)
    return _Room(
        env=env,
        light=light,
        key=key,
        ambient=float(rng.uniform(0.03, 0.04)),
        shadow_blur=7.0,
        shadow_depth=0.6,
        tint=(0.92, 0.97, 1.1),
        noise=0.009,
    )


_ROOMS = {Lighting.FULL: _full_room, Lighting.SIDE: _side_room, Lighting.DARK: _dark_room}


def _table_albedo(rng: np.random.Generator) -> tuple[FloatArray, float]:
    """A workbench top: an ESD mat, a cutting mat with a grid, wood or laminate."""
    shape = (FRAME_HEIGHT, FRAME_WIDTH)
    mottle = smooth_noise(rng, shape, (8, 6))
    speckle = rng.standard_normal(shape, dtype=np.float32)
    kind = int(rng.integers(4))
    if kind == 0:
        palette = ((0.13, 0.2, 0.27), (0.15, 0.22, 0.17), (0.2, 0.2, 0.21))
        base = np.array(palette[int(rng.integers(3))], np.float32)
        pattern = 1.0 + 0.07 * mottle + 0.04 * speckle
        sheen = 0.02
    elif kind == 1:
        palette = ((0.11, 0.25, 0.16), (0.21, 0.22, 0.24), (0.15, 0.18, 0.28))
        base = np.array(palette[int(rng.integers(3))], np.float32)
        pitch = float(rng.uniform(36, 48))
        gx = np.abs(((_GRID_X + rng.uniform(0, pitch)) % pitch) - pitch / 2) > pitch / 2 - 1.2
        gy = np.abs(((_GRID_Y + rng.uniform(0, pitch)) % pitch) - pitch / 2) > pitch / 2 - 1.2
        pattern = 1.0 + 0.05 * mottle + 0.03 * speckle + 0.55 * (gx | gy)
        sheen = 0.03
    elif kind == 2:
        base = np.array((0.42, 0.3, 0.19), np.float32) * np.float32(rng.uniform(0.8, 1.1))
        warp = smooth_noise(rng, shape, (3, 10))
        grain = np.sin(_GRID_Y * rng.uniform(0.25, 0.45) + 5.0 * warp)
        pattern = 1.0 + 0.1 * grain + 0.06 * mottle + 0.03 * speckle
        sheen = 0.04
    else:
        base = np.array((0.47, 0.46, 0.43), np.float32) * np.float32(rng.uniform(0.85, 1.05))
        pattern = 1.0 + 0.04 * mottle + 0.025 * speckle
        sheen = 0.025
    tint = 1.0 + rng.uniform(-0.06, 0.06, 3).astype(np.float32)
    albedo = pattern[..., None].astype(np.float32) * (base * tint)[None, None, :]
    return np.clip(albedo, 0.0, 1.0).astype(np.float32), sheen


def reflected_index(
    nx: FloatArray, ny: FloatArray, nz: FloatArray, view: FloatArray
) -> npt.NDArray[np.intp]:
    """Flat index into an environment map for the mirror direction of each pixel."""
    facing = 2.0 * (nx * view[..., 0] + ny * view[..., 1] + nz * view[..., 2])
    rx = facing * nx - view[..., 0]
    ry = facing * ny - view[..., 1]
    scale = np.float32((ENV_SIZE - 1) / 2)
    ix = np.clip((rx + 1.0) * scale, 0, ENV_SIZE - 1).astype(np.intp)
    iy = np.clip((ry + 1.0) * scale, 0, ENV_SIZE - 1).astype(np.intp)
    index: npt.NDArray[np.intp] = iy * ENV_SIZE + ix
    return index


_FLAT_REFLECTION = reflected_index(
    np.zeros((1, 1), np.float32),
    np.zeros((1, 1), np.float32),
    np.ones((1, 1), np.float32),
    VIEW_VECTORS,
)
"""Environment index of the table's own (flat, glossy) reflection at each frame pixel."""


def build_stage(rng: np.random.Generator) -> Stage:
    """The table, the room under each lighting and the noise bank of one instance."""
    albedo, sheen = _table_albedo(rng)
    white = rng.uniform(-0.05, 0.05, 3).astype(np.float32)
    illuminations = {}
    for lighting, make_room in _ROOMS.items():
        room = make_room(rng)
        env_soft = _soften(room.env).reshape(-1, 3)
        gain = np.asarray(room.tint, np.float32) * (1.0 + white) * np.float32(TONE_STEPS)
        response = (_VIGNETTE[..., None] * gain[None, None, :]).astype(np.float32)
        key_part = albedo * (room.key * room.light[2])[..., None]
        table_lit = albedo * np.float32(room.ambient)
        table_lit += key_part
        table_lit += np.float32(sheen) * np.take(env_soft, _FLAT_REFLECTION, axis=0)
        table_lit *= response
        key_part *= response
        shift = -room.light[:2] / room.light[2]
        illuminations[lighting] = Illumination(
            env_sharp=_double(room.env).reshape(-1, 3),
            env_soft=env_soft,
            light=room.light,
            key=room.key,
            ambient=room.ambient,
            response=response,
            table_lit=table_lit,
            table_key=key_part,
            shadow_shift=(float(shift[0]), float(shift[1])),
            shadow_blur=room.shadow_blur,
            shadow_depth=room.shadow_depth,
            noise=room.noise,
        )
    noise_shape = (FRAME_HEIGHT + NOISE_MARGIN, FRAME_WIDTH + NOISE_MARGIN, 3)
    noise_bank = rng.standard_normal(noise_shape, dtype=np.float32)
    return Stage(illuminations=illuminations, noise_bank=noise_bank)
