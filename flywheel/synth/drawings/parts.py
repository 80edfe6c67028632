"""Board-level parts shared by the circuit boards, the GPU board and the chip packages.

Each part is drawn where it is told, with finishes that give a board its mixed look: matte
lacquer and plastic next to bright tin, gold and silicon.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from flywheel.synth.canvas import Canvas, box, disc, ring
from flywheel.synth.finishes import ALUMINIUM, GOLD, TIN, Colour, black, matte, metal

FR4: Colour = (0.42, 0.38, 0.26)
SILKSCREEN: Colour = (0.72, 0.72, 0.68)
PASSIVE_BODIES: tuple[Colour, ...] = ((0.45, 0.38, 0.28), (0.3, 0.22, 0.14), (0.05, 0.05, 0.05))


def scatter(
    rng: np.random.Generator,
    region: tuple[float, float, float, float],
    columns: int,
    rows: int,
    fill: float,
) -> Iterator[tuple[float, float]]:
    """Jittered cell centres of a grid over ``region``; each cell is used with chance ``fill``."""
    left, top, right, bottom = region
    width, height = (right - left) / columns, (bottom - top) / rows
    for row in range(rows):
        for column in range(columns):
            if rng.random() >= fill:
                continue
            yield (
                left + (column + 0.5 + rng.uniform(-0.2, 0.2)) * width,
                top + (row + 0.5 + rng.uniform(-0.2, 0.2)) * height,
            )


def passive(canvas: Canvas, rng: np.random.Generator, x: float, y: float, length: float) -> None:
    """An SMD resistor or capacitor with its two soldered, shiny terminations."""
    turned = rng.random() < 0.4
    half_l, half_w = length / 2, length / 4
    body_colour = PASSIVE_BODIES[int(rng.integers(len(PASSIVE_BODIES)))]
    end = half_l * 0.32
    pads = metal(rng, TIN, polish=0.8)
    for side in (-1.0, 1.0):
        ox, oy = (
            (0.0, side * (half_l - end * 0.6)) if turned else (side * (half_l - end * 0.6), 0.0)
        )
        hx, hy = (half_w + 1.0, end + 1.2) if turned else (end + 1.2, half_w + 1.0)
        canvas.draw(box(x + ox, y + oy, hx, hy, 0.8), pads, lift=1.2, bevel=1.2)
    hx, hy = (half_w, half_l - end) if turned else (half_l - end, half_w)
    canvas.draw(box(x, y, hx, hy, 0.5), matte(rng, body_colour, gloss=0.05), lift=1.5, bevel=0.8)


def chip(
    canvas: Canvas,
    rng: np.random.Generator,
    x: float,
    y: float,
    half: tuple[float, float],
    leads_per_side: int,
    four_sides: bool,
) -> None:
    """A black plastic package with tin gull-wing leads on two or four sides."""
    half_w, half_h = half
    lead = metal(rng, TIN, polish=0.85)
    reach = max(3.0, min(half) * 0.22)
    sides = ((1, 0), (-1, 0), (0, 1), (0, -1)) if four_sides else ((0, 1), (0, -1))
    for sx, sy in sides:
        span = half_h if sx else half_w
        pitch = 2 * span * 0.86 / leads_per_side
        for k in range(leads_per_side):
            offset = -span * 0.86 + pitch * (k + 0.5)
            if sx:
                cx, cy, hx, hy = (
                    x + sx * (half_w + reach / 2),
                    y + offset,
                    reach / 2 + 1,
                    pitch * 0.24,
                )
            else:
                cx, cy, hx, hy = (
                    x + offset,
                    y + sy * (half_h + reach / 2),
                    pitch * 0.24,
                    reach / 2 + 1,
                )
            canvas.draw(box(cx, cy, hx, hy), lead, lift=1.0, bevel=1.0)
    canvas.draw(box(x, y, half_w, half_h, 1.0), black(rng), lift=3.0, bevel=1.5)
    canvas.draw(disc(x - half_w * 0.7, y - half_h * 0.7, min(half) * 0.08), None, lift=-0.6)


def header(
    canvas: Canvas, rng: np.random.Generator, x: float, y: float, pins: int, pitch: float
) -> None:
    """A two-row pin header: black plastic strip with square gold pins."""
    canvas.draw(box(x, y, pins * pitch / 2, pitch, 1.0), black(rng), lift=5.0, bevel=1.5)
    pin = metal(rng, GOLD, polish=0.85)
    for row in (-0.5, 0.5):
        for k in range(pins):
            px = x + (k - (pins - 1) / 2) * pitch
            canvas.draw(
                box(px, y + row * pitch, pitch * 0.2, pitch * 0.2), pin, lift=3.0, bevel=0.8
            )


def mounting_hole(
    canvas: Canvas, rng: np.random.Generator, x: float, y: float, radius: float
) -> None:
    """An unplated hole with its bare laminate ring: matte, and the table shows through."""
    canvas.draw(ring(x, y, radius * 1.7, radius), matte(rng, FR4), lift=0.3, bevel=1.0)
    canvas.cut(disc(x, y, radius))


def capacitor(canvas: Canvas, rng: np.random.Generator, x: float, y: float, radius: float) -> None:
    """An electrolytic can seen from above: dark sleeve, brushed aluminium top, vent cross."""
    sleeves: tuple[Colour, ...] = ((0.03, 0.03, 0.035), (0.04, 0.06, 0.14), (0.06, 0.06, 0.07))
    sleeve = matte(rng, sleeves[int(rng.integers(len(sleeves)))], gloss=0.06)
    canvas.draw(disc(x, y, radius), sleeve, lift=10.0, bevel=radius * 0.35)
    top = disc(x, y, radius * 0.8)
    canvas.draw(top, metal(rng, ALUMINIUM, polish=0.7), lift=0.5, bevel=1.0)
    canvas.brush(top, rng, 0.05)
    for angle in (0.0, np.pi / 2):
        canvas.draw(box(x, y, radius * 0.6, 0.7, 0.0, angle), None, lift=-0.8, bevel=0.8)


def pad_grid(
    canvas: Canvas,
    rng: np.random.Generator,
    x: float,
    y: float,
    count: int,
    pitch: float,
    tint: Colour = TIN,
) -> None:
    """A square grid of round shiny pads (a BGA footprint or a via field)."""
    pad = metal(rng, tint, polish=0.8)
    start = -(count - 1) / 2 * pitch
    for row in range(count):
        for column in range(count):
            cx, cy = x + start + column * pitch, y + start + row * pitch
            canvas.draw(disc(cx, cy, pitch * 0.3), pad, lift=0.6, bevel=0.8)


def traces(
    canvas: Canvas,
    rng: np.random.Generator,
    region: tuple[float, float, float, float],
    count: int,
    colour: Colour,
) -> None:
    """Copper traces under the lacquer: thin raised lines a shade lighter than the board."""
    lacquer = matte(rng, colour, gloss=0.1)
    left, top, right, bottom = region
    for _ in range(count):
        x, y = rng.uniform(left, right), rng.uniform(top, bottom)
        run = rng.uniform(20, 90)
        width = rng.uniform(0.6, 1.4)
        if rng.random() < 0.5:
            end = float(np.clip(x + run * rng.choice([-1, 1]), left, right))
            canvas.draw(box((x + end) / 2, y, abs(end - x) / 2 + width, width), lacquer, lift=0.3)
        else:
            end = float(np.clip(y + run * rng.choice([-1, 1]), top, bottom))
            canvas.draw(box(x, (y + end) / 2, width, abs(end - y) / 2 + width), lacquer, lift=0.3)


def silkscreen(
    canvas: Canvas, rng: np.random.Generator, region: tuple[float, float, float, float], count: int
) -> None:
    """White printed labels: short strokes in rows, like reference designators."""
    ink = matte(rng, SILKSCREEN, gloss=0.02)
    left, top, right, bottom = region
    for _ in range(count):
        x, y = rng.uniform(left, right), rng.uniform(top, bottom)
        for k in range(int(rng.integers(2, 5))):
            canvas.draw(box(x + k * 4.0, y, 1.4, 2.4), ink, lift=0.2, bevel=0.5)


def gold_fingers(
    canvas: Canvas, rng: np.random.Generator, x: float, y: float, span: float, height: float
) -> None:
    """An edge connector: a row of gold contacts along a board edge."""
    finger = metal(rng, GOLD, polish=0.9)
    pitch = max(height * 0.35, 3.0)
    count = int(span / pitch)
    for k in range(count):
        fx = x - span / 2 + (k + 0.5) * pitch
        canvas.draw(box(fx, y, pitch * 0.32, height / 2, 0.5), finger, lift=0.4, bevel=0.6)
