"""Chip packages seen from the top: a QFP with tin leads, a BGA with its mold cap."""

from __future__ import annotations

import numpy as np

from flywheel.synth.canvas import Canvas, Texture, box, disc
from flywheel.synth.drawings.parts import chip
from flywheel.synth.finishes import GOLD, black, matte, metal


def _marking(canvas: Canvas, rng: np.random.Generator, width: float) -> None:
    """Laser-etched type: rows of character cells a shade greyer than the epoxy."""
    ink = black(rng, sheen=0.02, tone=0.075)
    rows = int(rng.integers(2, 4))
    for row in range(rows):
        y = (row - (rows - 1) / 2) * 12.0
        characters = int(rng.integers(5, 10))
        for k in range(characters):
            x = (k - (characters - 1) / 2) * width / 9
            canvas.draw(box(x, y, width / 28, 4.0), ink, lift=-0.3, bevel=0.5)


def qfp(rng: np.random.Generator) -> Texture:
    """Quad flat package: black epoxy body, bright leads on all four sides (mixed)."""
    half = 62 * rng.uniform(0.92, 1.08)
    size = int(2 * half * 1.3) + 12
    canvas = Canvas(size, size)
    chip(canvas, rng, 0.0, 0.0, (half, half), int(rng.integers(14, 22)), four_sides=True)
    canvas.draw(disc(-half * 0.72, -half * 0.72, half * 0.07), black(rng, tone=0.02), lift=-1.0)
    _marking(canvas, rng, half)
    canvas.scatter_wear(rng, int(rng.integers(0, 4)), 0.4)
    return canvas.bake(thickness=10.0)


def bga(rng: np.random.Generator) -> Texture:
    """Ball grid array from the top: the black mold cap covers most of the substrate."""
    half = 72 * rng.uniform(0.92, 1.08)
    canvas = Canvas(int(2 * half) + 10, int(2 * half) + 10)
    substrate = matte(rng, (0.3, 0.31, 0.2), gloss=0.05)
    canvas.draw(box(0, 0, half, half, 2.0), substrate, lift=2.0, bevel=1.0)
    fiducial = metal(rng, GOLD)
    for sx, sy in ((-1, -1), (1, 1)):
        canvas.draw(disc(sx * (half - 5), sy * (half - 5), 2.0), fiducial, lift=0.3)
    cap = half * rng.uniform(0.84, 0.9)
    canvas.draw(box(0, 0, cap, cap, 2.0), black(rng), lift=8.0, bevel=2.0)
    canvas.draw(disc(-cap * 0.78, -cap * 0.78, cap * 0.06), None, lift=-0.8)
    _marking(canvas, rng, cap)
    canvas.scatter_wear(rng, int(rng.integers(0, 4)), 0.4)
    return canvas.bake(thickness=8.0)
