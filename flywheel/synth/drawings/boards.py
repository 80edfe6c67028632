"""Circuit boards: the green controller, the blue power board, the dense black board and the
bare graphics card. Lacquered boards with many small shiny joints read as mixed; the dense
black board keeps its shine to a few small pads, so it reads as dark."""

from __future__ import annotations

import numpy as np

from flywheel.synth.canvas import Canvas, Texture, box, disc
from flywheel.synth.drawings.parts import (
    capacitor,
    chip,
    gold_fingers,
    header,
    mounting_hole,
    pad_grid,
    passive,
    scatter,
    silkscreen,
    traces,
)
from flywheel.synth.finishes import (
    CHROME,
    GOLD,
    Colour,
    black,
    matte,
    metal,
    shade,
    solder_mask,
    vary,
)

GREEN_MASK: Colour = (0.05, 0.22, 0.09)
BLUE_MASK: Colour = (0.03, 0.09, 0.28)
BLACK_MASK: Colour = (0.028, 0.028, 0.032)


def _board(rng: np.random.Generator, length: float, width: float, mask: Colour) -> Canvas:
    """A fresh canvas with the lacquered board on it, a little larger than the board."""
    canvas = Canvas(int(length) + 10, int(width) + 10)
    canvas.draw(box(0, 0, length / 2, width / 2, 4.0), solder_mask(rng, mask), lift=2.0)
    return canvas


def _corner_holes(
    canvas: Canvas, rng: np.random.Generator, half_l: float, half_w: float, radius: float
) -> None:
    inset = radius * 2.6
    for sx in (-1, 1):
        for sy in (-1, 1):
            mounting_hole(canvas, rng, sx * (half_l - inset), sy * (half_w - inset), radius)


def green_pcb(rng: np.random.Generator) -> Texture:
    """Controller board: ICs, many passives, a pin header, a USB socket, silkscreen."""
    scale = rng.uniform(0.92, 1.07)
    length, width = 320 * scale, 215 * scale * rng.uniform(0.94, 1.06)
    half_l, half_w = length / 2, width / 2
    mask = vary(GREEN_MASK, rng, 0.12)
    canvas = _board(rng, length, width, mask)
    region = (-half_l + 24, -half_w + 20, half_l - 24, half_w - 34)
    traces(canvas, rng, region, 45, shade(mask, 1.7))
    for x, y in scatter(
        rng, (-half_l * 0.55, -half_w * 0.5, half_l * 0.45, half_w * 0.3), 2, 1, 1.0
    ):
        chip(canvas, rng, x, y, (rng.uniform(18, 26), rng.uniform(18, 26)), 10, four_sides=True)
    for x, y in scatter(rng, region, 10, 7, 0.55):
        if abs(x + half_l * 0.05) < half_l * 0.42 and -half_w * 0.62 < y < half_w * 0.45:
            continue
        passive(canvas, rng, x, y, rng.uniform(9, 14))
    header(canvas, rng, -half_l * 0.15, half_w - 14, int(rng.integers(8, 13)), 7.5)
    usb_y = rng.uniform(-half_w * 0.4, half_w * 0.2)
    canvas.draw(box(half_l - 12, usb_y, 16, 12, 2.0), metal(rng, CHROME, polish=0.9), lift=9.0)
    silkscreen(canvas, rng, region, 14)
    _corner_holes(canvas, rng, half_l, half_w, 5.5)
    canvas.scatter_wear(rng, int(rng.integers(0, 5)), 0.5)
    return canvas.bake(thickness=9.0)


def blue_pcb(rng: np.random.Generator) -> Texture:
    """Power board: a bank of electrolytic capacitors, a regulator, gold edge fingers."""
    scale = rng.uniform(0.92, 1.07)
    length, width = 330 * scale, 200 * scale * rng.uniform(0.94, 1.06)
    half_l, half_w = length / 2, width / 2
    mask = vary(BLUE_MASK, rng, 0.12)
    canvas = _board(rng, length, width, mask)
    traces(
        canvas, rng, (-half_l + 20, -half_w + 20, half_l - 20, half_w - 30), 35, (0.08, 0.16, 0.42)
    )
    radius = rng.uniform(14, 18)
    bank_x = -half_l + 30 + radius
    for column in range(int(rng.integers(3, 5))):
        for row in (-1, 1):
            cx = bank_x + column * (2 * radius + 4)
            capacitor(canvas, rng, cx, row * (radius + 3) - half_w * 0.12, radius)
    regulator_x = half_l * 0.45
    canvas.draw(box(regulator_x, -half_w * 0.3, 14, 12, 1.0), black(rng), lift=5.0)
    canvas.draw(box(regulator_x, -half_w * 0.3 - 15, 10, 3.5), metal(rng, polish=0.7), lift=1.0)
    for x, y in scatter(rng, (0, -half_w + 18, half_l - 20, half_w - 30), 7, 5, 0.5):
        if abs(x - regulator_x) < 24 and abs(y + half_w * 0.3) < 26:
            continue
        passive(canvas, rng, x, y, rng.uniform(9, 13))
    gold_fingers(canvas, rng, half_l * 0.2, half_w - 8, length * 0.45, 14.0)
    silkscreen(canvas, rng, (-half_l + 20, -half_w + 14, half_l - 20, half_w - 30), 10)
    _corner_holes(canvas, rng, half_l, half_w, 5.0)
    canvas.scatter_wear(rng, int(rng.integers(0, 5)), 0.5)
    return canvas.bake(thickness=26.0)


def dense_black_pcb(rng: np.random.Generator) -> Texture:
    """High-density board in black lacquer: tiny black parts, an empty BGA footprint."""
    scale = rng.uniform(0.92, 1.07)
    length, width = 290 * scale, 200 * scale * rng.uniform(0.94, 1.06)
    half_l, half_w = length / 2, width / 2
    canvas = _board(rng, length, width, vary(BLACK_MASK, rng, 0.1))
    traces(
        canvas, rng, (-half_l + 14, -half_w + 14, half_l - 14, half_w - 14), 60, (0.05, 0.05, 0.055)
    )
    footprint_x = rng.uniform(-half_l * 0.35, -half_l * 0.1)
    pitch = rng.uniform(4.2, 5.2)
    count = int(rng.integers(10, 14))
    reach = count * pitch / 2 + 6
    for x, y in scatter(rng, (-half_l + 12, -half_w + 12, half_l - 12, half_w - 12), 18, 12, 0.6):
        if abs(x - footprint_x) < reach and abs(y) < reach:
            continue
        if rng.random() < 0.15:
            chip(canvas, rng, x, y, (6.0, 4.0), 3, four_sides=False)
        else:
            canvas.draw(box(x, y, 2.6, 1.3, 0.3), black(rng), lift=1.0, bevel=0.6)
    pad_grid(canvas, rng, footprint_x, 0.0, count, pitch)
    test_pad = metal(rng, GOLD, polish=0.85)
    for _ in range(int(rng.integers(4, 8))):
        x, y = rng.uniform(half_l * 0.3, half_l - 14), rng.uniform(-half_w + 14, half_w - 14)
        canvas.draw(disc(x, y, 2.8), test_pad, lift=0.4)
    pad_grid(canvas, rng, half_l * 0.55, -half_w * 0.55, 4, 5.0)
    canvas.scatter_wear(rng, int(rng.integers(0, 4)), 0.5)
    return canvas.bake(thickness=7.0)


def gpu_board(rng: np.random.Generator) -> Texture:
    """A graphics card without its cooler: die, memory, VRM chokes, PCIe fingers."""
    scale = rng.uniform(0.93, 1.06)
    length, width = 370 * scale, 160 * scale * rng.uniform(0.95, 1.05)
    half_l, half_w = length / 2, width / 2
    masks: tuple[Colour, ...] = ((0.03, 0.03, 0.035), (0.03, 0.1, 0.05))
    canvas = _board(rng, length, width, vary(masks[int(rng.integers(2))], rng, 0.1))
    traces(
        canvas, rng, (-half_l + 16, -half_w + 16, half_l - 16, half_w - 26), 40, (0.06, 0.12, 0.08)
    )
    die_x = rng.uniform(-half_l * 0.25, -half_l * 0.1)
    canvas.draw(box(die_x, -4, 34, 34, 2.0), matte(rng, (0.28, 0.3, 0.2)), lift=2.5)
    silicon = metal(rng, (0.7, 0.72, 0.8), polish=0.85)
    canvas.draw(box(die_x, -4, 21, 19, 0.5), silicon, lift=1.2, bevel=0.8)
    memory = black(rng)
    for k in range(6):
        mx = die_x + (k % 3 - 1) * 34
        my = -4 + (50 if k < 3 else -50)
        if abs(my) < half_w - 12:
            canvas.draw(box(mx, my, 13, 10, 0.8), memory, lift=2.5, bevel=1.0)
    choke = matte(rng, (0.32, 0.32, 0.33), gloss=0.04)
    vrm_x = half_l * 0.45
    for column in range(4):
        for row in (-1, 0, 1):
            cx, cy = vrm_x + (column - 1.5) * 22, row * 22 - 8
            canvas.draw(box(cx, cy, 9, 9, 1.5), choke, lift=8.0, bevel=1.5)
        capacitor(canvas, rng, vrm_x + (column - 1.5) * 22, half_w - 28, 6.5)
    for x, y in scatter(rng, (-half_l + 12, -half_w + 12, half_l - 12, half_w - 30), 16, 6, 0.35):
        if abs(x - die_x) < 60 or abs(x - vrm_x) < 50:
            continue
        passive(canvas, rng, x, y, rng.uniform(7, 10))
    canvas.draw(box(-half_l + 40, -half_w + 12, 24, 9, 1.0), black(rng), lift=10.0)
    gold_fingers(canvas, rng, -half_l * 0.1, half_w - 7, length * 0.5, 12.0)
    canvas.scatter_wear(rng, int(rng.integers(0, 4)), 0.5)
    return canvas.bake(thickness=12.0)
