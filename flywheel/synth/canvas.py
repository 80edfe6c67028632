"""Drawing an object's material layers in its own frame, one texture pixel per photo pixel.

Shapes are signed distance functions (pixels, negative inside) with a bounding box, so each
primitive touches only its own window of the canvas and its edges come out anti-aliased. A
canvas accumulates what the renderer needs per pixel: coverage, diffuse albedo, sharp mirror
reflectance, blurred gloss, height (for normals) and a micro-normal grain (brushing, scratches).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from PIL import Image

from flywheel.synth.finishes import Finish
from scanhd.arrays import FloatArray

Distance = Callable[[FloatArray, FloatArray], FloatArray]


@dataclass(frozen=True)
class Shape:
    """A planar region: signed distance to its edge and its box (left, top, right, bottom)."""

    distance: Distance
    bounds: tuple[float, float, float, float]

    def __or__(self, other: Shape) -> Shape:
        a, b = self.distance, other.distance
        return Shape(lambda x, y: np.minimum(a(x, y), b(x, y)), _union(self.bounds, other.bounds))

    def __sub__(self, other: Shape) -> Shape:
        a, b = self.distance, other.distance
        return Shape(lambda x, y: np.maximum(a(x, y), -b(x, y)), self.bounds)

    def __and__(self, other: Shape) -> Shape:
        a, b = self.distance, other.distance
        left, top, right, bottom = self.bounds
        o_left, o_top, o_right, o_bottom = other.bounds
        bounds = (max(left, o_left), max(top, o_top), min(right, o_right), min(bottom, o_bottom))
        return Shape(lambda x, y: np.maximum(a(x, y), b(x, y)), bounds)


def _union(
    a: tuple[float, float, float, float], b: tuple[float, float, float, float]
) -> tuple[float, float, float, float]:
    return (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))


def box(
    cx: float, cy: float, half_w: float, half_h: float, radius: float = 0.0, angle: float = 0.0
) -> Shape:
    """A rectangle with rounded corners, turned by ``angle`` radians about its centre."""
    cos, sin = float(np.cos(angle)), float(np.sin(angle))
    corner = min(radius, half_w, half_h)

    def distance(x: FloatArray, y: FloatArray) -> FloatArray:
        dx, dy = x - cx, y - cy
        qx = np.abs(cos * dx + sin * dy) - (half_w - corner)
        qy = np.abs(-sin * dx + cos * dy) - (half_h - corner)
        outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
        inside = np.minimum(np.maximum(qx, qy), 0.0)
        return (outside + inside - corner).astype(np.float32, copy=False)

    reach_x = abs(cos) * half_w + abs(sin) * half_h
    reach_y = abs(sin) * half_w + abs(cos) * half_h
    return Shape(distance, (cx - reach_x, cy - reach_y, cx + reach_x, cy + reach_y))


def disc(cx: float, cy: float, radius: float) -> Shape:
    """A filled circle."""

    def distance(x: FloatArray, y: FloatArray) -> FloatArray:
        centre_distance: FloatArray = np.hypot(x - cx, y - cy)
        return centre_distance - np.float32(radius)

    return Shape(distance, (cx - radius, cy - radius, cx + radius, cy + radius))


def ring(cx: float, cy: float, outer: float, inner: float) -> Shape:
    """An annulus."""
    return disc(cx, cy, outer) - disc(cx, cy, inner)


def capsule(ax: float, ay: float, bx: float, by: float, radius_a: float, radius_b: float) -> Shape:
    """A stroke from a to b whose half-width tapers from ``radius_a`` to ``radius_b``."""
    length_sq = max((bx - ax) ** 2 + (by - ay) ** 2, 1e-6)

    def distance(x: FloatArray, y: FloatArray) -> FloatArray:
        t = np.clip(((x - ax) * (bx - ax) + (y - ay) * (by - ay)) / length_sq, 0.0, 1.0)
        along = np.hypot(x - (ax + t * (bx - ax)), y - (ay + t * (by - ay)))
        return (along - (radius_a + t * (radius_b - radius_a))).astype(np.float32, copy=False)

    reach = max(radius_a, radius_b)
    bounds = (min(ax, bx) - reach, min(ay, by) - reach, max(ax, bx) + reach, max(ay, by) + reach)
    return Shape(distance, bounds)


@dataclass(frozen=True)
class Texture:
    """A baked object, packed into 8-bit images so warping it into a photo is cheap.

    ``surface`` holds the sqrt-encoded albedo, ``reflect`` the mirror reflectance
    and gloss, ``normal`` the normal's x and y. ``thickness`` (pixels) sets shadow length.
    """

    surface: Image.Image
    reflect: Image.Image
    normal: Image.Image
    cover: Image.Image
    thickness: float

    @property
    def size(self) -> tuple[int, int]:
        """Width and height in pixels."""
        return self.surface.size


class Canvas:
    """Material layers of one object, centred on the origin, u to the right and v down."""

    def __init__(self, width: int, height: int) -> None:
        self.width, self.height = width, height
        self.xs = np.arange(width, dtype=np.float32) - (width - 1) / 2
        self.ys = np.arange(height, dtype=np.float32) - (height - 1) / 2
        self.cover = np.zeros((height, width), np.float32)
        self.elevation = np.zeros((height, width), np.float32)
        self.albedo = np.zeros((height, width, 3), np.float32)
        self.mirror = np.zeros((height, width, 3), np.float32)
        self.gloss = np.zeros((height, width), np.float32)
        self.grain = np.zeros((height, width, 2), np.float32)

    def _window(self, shape: Shape, margin: float) -> tuple[slice, slice, FloatArray] | None:
        """The canvas slices around ``shape`` and its distance field over them."""
        left, top, right, bottom = shape.bounds
        x0 = max(int(np.floor(left + (self.width - 1) / 2 - margin)), 0)
        x1 = min(int(np.ceil(right + (self.width - 1) / 2 + margin)) + 1, self.width)
        y0 = max(int(np.floor(top + (self.height - 1) / 2 - margin)), 0)
        y1 = min(int(np.ceil(bottom + (self.height - 1) / 2 + margin)) + 1, self.height)
        if x0 >= x1 or y0 >= y1:
            return None
        rows, cols = slice(y0, y1), slice(x0, x1)
        return rows, cols, shape.distance(self.xs[None, cols], self.ys[rows, None])

    def draw(
        self, shape: Shape, finish: Finish | None, *, lift: float = 0.0, bevel: float = 1.5
    ) -> None:
        """Paint ``shape`` with ``finish`` and raise it by ``lift`` pixels over ``bevel`` pixels.

        A negative lift sinks a pocket; ``finish=None`` changes the relief only.
        """
        window = self._window(shape, bevel + 2.0)
        if window is None:
            return
        rows, cols, distance = window
        inside = np.clip(0.5 - distance, 0.0, 1.0)
        if lift:
            ramp = np.clip(-distance / max(bevel, 0.5), 0.0, 1.0)
            self.elevation[rows, cols] += lift * ramp * ramp * (3.0 - 2.0 * ramp)
        if finish is None:
            return
        np.maximum(self.cover[rows, cols], inside, out=self.cover[rows, cols])
        weight = inside[..., None]
        for layer, value in ((self.albedo, finish.albedo), (self.mirror, finish.mirror)):
            target = np.asarray(value, np.float32)
            layer[rows, cols] += (target - layer[rows, cols]) * weight
        self.gloss[rows, cols] += (finish.gloss - self.gloss[rows, cols]) * inside

    def cut(self, shape: Shape) -> None:
        """Remove ``shape`` from the object (a through-hole shows the table)."""
        window = self._window(shape, 2.0)
        if window is not None:
            rows, cols, distance = window
            self.cover[rows, cols] *= np.clip(distance + 0.5, 0.0, 1.0)

    def wear(
        self, shape: Shape, *, mirror_scale: float, albedo_shift: float, groove: float
    ) -> None:
        """Dull and lighten ``shape`` and cut a shallow groove: scratches and rubbed spots."""
        window = self._window(shape, 1.0)
        if window is None:
            return
        rows, cols, distance = window
        inside = np.clip(0.5 - distance, 0.0, 1.0) * self.cover[rows, cols]
        self.mirror[rows, cols] *= (1.0 - (1.0 - mirror_scale) * inside)[..., None]
        self.albedo[rows, cols] += (albedo_shift * inside)[..., None]
        self.elevation[rows, cols] -= groove * inside

    def brush(self, shape: Shape, rng: np.random.Generator, strength: float) -> None:
        """Brushed or lapped finish: fine streaks along u that tilt the normals slightly."""
        window = self._window(shape, 0.0)
        if window is None:
            return
        rows, cols, distance = window
        height, width = distance.shape
        streaks = rng.standard_normal((height, 1)).astype(np.float32)
        streaks = streaks + 0.35 * rng.standard_normal((height, width)).astype(np.float32)
        inside = np.clip(0.5 - distance, 0.0, 1.0)
        self.grain[rows, cols, 1] += strength * streaks * inside

    def scatter_wear(self, rng: np.random.Generator, count: int, depth: float) -> None:
        """Scratches at random places on the object, fewer or more per instance."""
        for _ in range(count):
            x = float(rng.uniform(self.xs[0], self.xs[-1]))
            y = float(rng.uniform(self.ys[0], self.ys[-1]))
            angle = float(rng.uniform(0.0, np.pi))
            length = float(rng.uniform(6.0, 40.0))
            dx, dy = np.cos(angle) * length / 2, np.sin(angle) * length / 2
            stroke = capsule(x - dx, y - dy, x + dx, y + dy, 0.7, 0.5)
            self.wear(stroke, mirror_scale=0.55, albedo_shift=0.03 * depth, groove=0.4 * depth)

    def bake(self, thickness: float) -> Texture:
        """Turn the layers into a :class:`Texture` (normals from the height's slope)."""
        slope_y, slope_x = np.gradient(self.elevation)
        nx = -slope_x + self.grain[..., 0]
        ny = -slope_y + self.grain[..., 1]
        norm = np.sqrt(nx * nx + ny * ny + 1.0)
        albedo = np.sqrt(np.clip(self.albedo, 0.0, 1.0))
        reflect = np.dstack([np.clip(self.mirror, 0.0, 1.0), np.clip(self.gloss, 0.0, 1.0)])
        normal = np.dstack([nx / norm, ny / norm]) * 127.0 + 128.0
        return Texture(
            surface=Image.fromarray(_to_bytes(albedo * 255.0), "RGB"),
            reflect=Image.fromarray(_to_bytes(reflect * 255.0), "RGBA"),
            normal=Image.fromarray(_to_bytes(normal), "LA"),
            cover=Image.fromarray(_to_bytes(self.cover * 255.0), "L"),
            thickness=thickness,
        )


def _to_bytes(values: npt.NDArray[np.floating]) -> npt.NDArray[np.uint8]:
    packed: npt.NDArray[np.uint8] = np.clip(np.rint(values), 0, 255).astype(np.uint8)
    return packed
