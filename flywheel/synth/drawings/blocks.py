"""Calibration artefacts: a ceramic gauge block, a steel step block, a black anodized block."""

from __future__ import annotations

import numpy as np

from flywheel.synth.canvas import Canvas, Texture, box, disc, ring
from flywheel.synth.finishes import STEEL, black, matte, metal


def gauge_block(rng: np.random.Generator) -> Texture:
    """Ceramic gauge block: matte white-grey top face, fine chamfered edges, size engraving."""
    scale = rng.uniform(0.9, 1.08)
    half_l, half_w = 125 * scale, 42 * scale * rng.uniform(0.9, 1.1)
    canvas = Canvas(int(2 * half_l) + 10, int(2 * half_w) + 10)
    ceramic = matte(rng, (0.6, 0.58, 0.54), gloss=0.03)
    canvas.draw(box(0, 0, half_l, half_w, 2.0), ceramic, lift=30.0, bevel=3.0)
    engraving = matte(rng, (0.3, 0.3, 0.3), gloss=0.0)
    x0 = -half_l * 0.8
    for k in range(int(rng.integers(3, 6))):
        canvas.draw(box(x0 + k * 7.0, -half_w * 0.6, 2.2, 4.0), engraving, lift=-0.3, bevel=0.5)
    canvas.scatter_wear(rng, int(rng.integers(0, 5)), 0.4)
    return canvas.bake(thickness=36.0)


def step_block(rng: np.random.Generator) -> Texture:
    """Lapped steel step gauge: parallel mirror faces at rising heights, sharp step edges."""
    scale = rng.uniform(0.9, 1.06)
    half_l, half_w = 130 * scale, 78 * scale * rng.uniform(0.92, 1.08)
    canvas = Canvas(int(2 * half_l) + 10, int(2 * half_w) + 10)
    steel = metal(rng, STEEL, polish=0.9)
    canvas.draw(box(0, 0, half_l, half_w, 1.5), steel, lift=14.0, bevel=1.5)
    steps = int(rng.integers(3, 6))
    width = 2 * half_l / (steps + 1)
    for k in range(1, steps + 1):
        left = -half_l + k * width
        face = box((left + half_l) / 2, 0, (half_l - left) / 2, half_w, 0.5)
        canvas.draw(face, steel, lift=10.0, bevel=3.0)
    for k in range(steps + 1):
        centre = -half_l + (k + 0.5) * width
        dome = box(centre, 0, width / 2 - 2, half_w - 2)
        canvas.draw(dome, None, lift=float(rng.uniform(-2.0, 2.0)), bevel=width / 2)
    canvas.brush(box(0, 0, half_l, half_w), rng, 0.02)
    canvas.scatter_wear(rng, int(rng.integers(0, 6)), 0.5)
    return canvas.bake(thickness=50.0)


def anodized_block(rng: np.random.Generator) -> Texture:
    """Black anodized aluminium: satin top face with a cavity, a slot and threaded holes."""
    scale = rng.uniform(0.9, 1.07)
    half_l, half_w = 118 * scale, 88 * scale * rng.uniform(0.92, 1.08)
    canvas = Canvas(int(2 * half_l) + 10, int(2 * half_w) + 10)
    anodize = black(rng, sheen=0.02, tone=0.035)
    canvas.draw(box(0, 0, half_l, half_w, 4.0), anodize, lift=40.0, bevel=2.5)
    pocket = black(rng, sheen=0.02, tone=0.022)
    cavity_x = rng.uniform(-half_l * 0.55, -half_l * 0.3)
    cavity = box(cavity_x, -half_w * 0.25, rng.uniform(26, 36), rng.uniform(20, 28), 6.0)
    canvas.draw(cavity, pocket, lift=-22.0, bevel=5.0)
    slot = box(half_l * 0.2, half_w * 0.55, rng.uniform(50, 75), 7.0, 7.0)
    canvas.draw(slot, pocket, lift=-15.0, bevel=3.0)
    for k in range(int(rng.integers(2, 5))):
        x, y = half_l * 0.55, -half_w * 0.6 + k * 24.0
        canvas.draw(disc(x, y, 5.5), pocket, lift=-10.0, bevel=2.0)
        canvas.draw(ring(x, y, 4.5, 3.8), None, lift=-0.8, bevel=0.6)
    canvas.scatter_wear(rng, int(rng.integers(1, 8)), 3.0)
    return canvas.bake(thickness=46.0)
