"""Phones seen from the back: a glass back with a metal frame, or a matte painted back."""

from __future__ import annotations

import numpy as np

from flywheel.synth.canvas import Canvas, Texture, box, disc, ring
from flywheel.synth.finishes import CHROME, STEEL, Colour, Finish, black, glass, matte, metal, shade

_GLASS_BODIES: tuple[Colour, ...] = (
    (0.02, 0.02, 0.025),
    (0.02, 0.03, 0.07),
    (0.05, 0.02, 0.025),
    (0.02, 0.045, 0.04),
)
_PAINTS: tuple[Colour, ...] = (
    (0.3, 0.36, 0.3),
    (0.48, 0.42, 0.34),
    (0.44, 0.44, 0.45),
    (0.26, 0.32, 0.42),
    (0.5, 0.36, 0.36),
)


def _outline(rng: np.random.Generator) -> tuple[Canvas, float, float, float]:
    scale = rng.uniform(0.92, 1.07)
    length, width = 290 * scale, 142 * scale * rng.uniform(0.95, 1.05)
    canvas = Canvas(int(length) + 12, int(width) + 12)
    return canvas, length / 2, width / 2, float(rng.uniform(17, 26))


def _camera(
    canvas: Canvas, rng: np.random.Generator, half_l: float, half_w: float, housing: Finish
) -> None:
    """Camera island near one corner: raised glass or painted housing, chrome-ringed lenses."""
    side = float(rng.uniform(44, 58))
    cx, cy = -half_l + 12 + side / 2, -half_w + 12 + side / 2
    canvas.draw(box(cx, cy, side / 2, side / 2, side * 0.26), housing, lift=3.0, bevel=3.0)
    spots = ((-1, -1), (-1, 1), (1, -1))[: int(rng.integers(2, 4))]
    quarter = side * 0.22
    lens = Finish(albedo=(0.01, 0.01, 0.015), mirror=(0.35, 0.37, 0.45), gloss=0.05)
    for sx, sy in spots:
        lx, ly = cx + sx * quarter, cy + sy * quarter
        canvas.draw(ring(lx, ly, side * 0.19, side * 0.15), metal(rng, CHROME), lift=1.5, bevel=1.0)
        canvas.draw(disc(lx, ly, side * 0.15), lens, lift=-0.5, bevel=2.0)
    canvas.draw(disc(cx + quarter, cy + quarter, 3.5), matte(rng, (0.62, 0.56, 0.4)), lift=0.3)


def _edge_details(
    canvas: Canvas, rng: np.random.Generator, half_l: float, half_w: float, buttons: Finish
) -> None:
    """Side buttons on one long edge, the charging port and speaker holes on a short edge."""
    for offset in rng.uniform(-half_l * 0.5, half_l * 0.4, int(rng.integers(2, 4))):
        canvas.draw(box(float(offset), -half_w - 0.5, 12, 2.0, 1.0), buttons, lift=4.0)
    hole = black(rng, tone=0.015)
    canvas.draw(box(half_l - 1.5, 0, 2.0, 9.0, 1.5), hole, lift=-2.0)
    for k in range(int(rng.integers(4, 7))):
        canvas.draw(disc(half_l - 2.5, 14 + k * 3.5, 1.1), hole, lift=-1.0)


def _fingerprints(canvas: Canvas, rng: np.random.Generator, half_l: float, half_w: float) -> None:
    for _ in range(int(rng.integers(0, 5))):
        x, y = rng.uniform(-half_l, half_l), rng.uniform(-half_w, half_w)
        canvas.wear(disc(x, y, rng.uniform(7, 14)), mirror_scale=0.8, albedo_shift=0.01, groove=0)


def glossy_phone(rng: np.random.Generator) -> Texture:
    """Glass back in a polished steel frame: reflects the room like a dark mirror."""
    canvas, half_l, half_w, corner = _outline(rng)
    frame = metal(rng, STEEL if rng.random() < 0.5 else CHROME)
    canvas.draw(box(0, 0, half_l, half_w, corner), frame, lift=7.0, bevel=5.0)
    body = _GLASS_BODIES[int(rng.integers(len(_GLASS_BODIES)))]
    back = glass(rng, body)
    canvas.draw(box(0, 0, half_l - 3.5, half_w - 3.5, corner - 3), back, lift=1.0, bevel=2.0)
    _camera(canvas, rng, half_l, half_w, glass(rng, body))
    _edge_details(canvas, rng, half_l, half_w, frame)
    _fingerprints(canvas, rng, half_l, half_w)
    canvas.scatter_wear(rng, int(rng.integers(0, 6)), 0.4)
    return canvas.bake(thickness=16.0)


def matte_phone(rng: np.random.Generator) -> Texture:
    """Painted matte back with an embossed logo and a glass camera bump."""
    canvas, half_l, half_w, corner = _outline(rng)
    paint = _PAINTS[int(rng.integers(len(_PAINTS)))]
    back = matte(rng, paint, gloss=0.035)
    canvas.draw(box(0, 0, half_l, half_w, corner), back, lift=8.0, bevel=6.0)
    _camera(canvas, rng, half_l, half_w, glass(rng, (0.02, 0.02, 0.025)))
    logo = matte(rng, shade(back.albedo, 1.12), gloss=0.05)
    canvas.draw(disc(half_l * 0.12, 0, rng.uniform(9, 13)), logo, lift=0.6, bevel=1.0)
    _edge_details(canvas, rng, half_l, half_w, back)
    canvas.scatter_wear(rng, int(rng.integers(0, 6)), 0.6)
    return canvas.bake(thickness=16.0)
