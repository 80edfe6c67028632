"""Hand tools: chrome wrench, black pliers, aluminium caliper, steel screwdriver."""

from __future__ import annotations

import numpy as np

from flywheel.synth.canvas import Canvas, Texture, box, capsule, disc
from flywheel.synth.finishes import ALUMINIUM, CHROME, STEEL, Colour, black, matte, metal

_HANDLE_PAINTS: tuple[Colour, ...] = (
    (0.55, 0.44, 0.08),
    (0.5, 0.16, 0.1),
    (0.18, 0.3, 0.5),
    (0.55, 0.3, 0.08),
    (0.25, 0.42, 0.25),
)


def wrench(rng: np.random.Generator) -> Texture:
    """Combination wrench: open jaw at one end, box ring at the other, fluted chrome handle."""
    scale = rng.uniform(0.9, 1.08)
    length = 360 * scale
    head = 33 * scale * rng.uniform(0.94, 1.06)
    half_l = length / 2
    canvas = Canvas(int(length) + 12, int(2 * head) + 14)
    chrome = metal(rng, CHROME, polish=0.92)
    shank = capsule(-half_l + head, 0, half_l - head, 0, head * 0.42, head * 0.36)
    canvas.draw(shank, chrome, lift=9.0, bevel=8.0)
    canvas.draw(box(0, 0, half_l * 0.55, head * 0.13, head * 0.1), None, lift=-2.0, bevel=2.0)

    jaw_x = half_l - head
    opening = head * rng.uniform(0.4, 0.5)
    tilt = np.radians(15.0)
    mouth = box(jaw_x + head * 0.7, 0, head * 0.9, opening, opening * 0.3, tilt)
    canvas.draw(disc(jaw_x, 0, head) - mouth, chrome, lift=10.0, bevel=7.0)
    canvas.cut(mouth)

    ring_x = -half_l + head
    canvas.draw(disc(ring_x, 0, head * 0.94), chrome, lift=10.0, bevel=7.0)
    canvas.draw(disc(ring_x, 0, head * 0.62), None, lift=-4.0, bevel=3.0)
    canvas.cut(disc(ring_x, 0, head * 0.5))

    for k in range(int(rng.integers(3, 6))):
        x = -half_l * 0.35 + k * 6.0
        canvas.wear(box(x, 0, 1.8, 3.2), mirror_scale=0.5, albedo_shift=0.02, groove=0.6)
    canvas.scatter_wear(rng, int(rng.integers(0, 8)), 0.6)
    return canvas.bake(thickness=14.0)


def pliers(rng: np.random.Generator) -> Texture:
    """Side cutters: black oxide head with pivot and cutting edge, black rubber grips."""
    scale = rng.uniform(0.9, 1.08)
    length = 330 * scale
    half_l = length / 2
    spread = rng.uniform(22, 34) * scale
    canvas = Canvas(int(length) + 12, int(2 * spread) + 44)
    oxide = black(rng, sheen=0.06, tone=0.045)
    rubber = black(rng, sheen=0.025, tone=0.03)
    pivot_x = half_l - 95 * scale
    for side in (-1.0, 1.0):
        arm = capsule(pivot_x, side * 4, -half_l + 12, side * spread, 10.0, 12.0)
        canvas.draw(arm, oxide, lift=8.0, bevel=7.0)
        grip = capsule(
            pivot_x - 75 * scale, side * spread * 0.45, -half_l + 12, side * spread, 13, 15
        )
        canvas.draw(grip, rubber, lift=11.0, bevel=9.0)
    nose = capsule(pivot_x, 0, half_l - 8, 0, 19.0, 6.0)
    canvas.draw(nose, oxide, lift=9.0, bevel=7.0)
    canvas.draw(box((pivot_x + half_l) / 2 + 8, 0, (half_l - pivot_x) / 2 - 14, 0.8), None, lift=-4)
    canvas.wear(
        capsule(pivot_x + 20, 0, half_l - 14, 0, 1.4, 0.8),
        mirror_scale=1.0,
        albedo_shift=0.02,
        groove=0.0,
    )
    canvas.draw(disc(pivot_x, 0, 21.0), oxide, lift=10.0, bevel=6.0)
    canvas.draw(disc(pivot_x, 0, 7.0), black(rng, sheen=0.08, tone=0.06), lift=1.5, bevel=2.0)
    canvas.scatter_wear(rng, int(rng.integers(0, 6)), 1.0)
    return canvas.bake(thickness=15.0)


def caliper(rng: np.random.Generator) -> Texture:
    """Vernier caliper: satin aluminium beam with its scale, slider, polished jaws, depth rod."""
    scale = rng.uniform(0.92, 1.05)
    length = 370 * scale
    half_l = length / 2
    canvas = Canvas(int(length) + 40, 150)
    satin = matte(rng, ALUMINIUM if rng.random() < 0.5 else (0.55, 0.56, 0.58), gloss=0.05)
    polished = metal(rng, STEEL, polish=0.88)
    beam_y = -22.0
    canvas.draw(box(0, beam_y, half_l, 15, 1.5), satin, lift=5.0, bevel=1.5)
    ink = black(rng, sheen=0.0, tone=0.06)
    tick = 5.4 * scale
    x, count = -half_l + 40, 0
    while x < half_l - 12:
        reach = 5.5 if count % 5 else 9.0
        canvas.draw(box(x, beam_y - 15 + reach / 2, 0.55, reach / 2), ink, lift=-0.2, bevel=0.3)
        if count % 10 == 0:
            canvas.draw(box(x, beam_y + 2, 1.5, 2.6), ink, lift=-0.2, bevel=0.3)
        x += tick
        count += 1
    canvas.draw(
        capsule(half_l - 4, beam_y + 8, half_l + 18, beam_y + 8, 2.0, 2.0),
        polished,
        lift=2.0,
        bevel=2.0,
    )

    fixed_x = -half_l + 14
    canvas.draw(
        capsule(fixed_x, beam_y + 10, fixed_x - 4, 66, 13.0, 3.0), polished, lift=5.0, bevel=2.0
    )
    canvas.draw(
        capsule(fixed_x, beam_y - 10, fixed_x + 6, -66, 7.0, 2.0), polished, lift=4.0, bevel=2.0
    )
    slider_x = fixed_x + 40 + rng.uniform(0, half_l * 0.7)
    canvas.draw(box(slider_x, beam_y + 2, 42, 22, 3.0), satin, lift=9.0, bevel=2.0)
    canvas.draw(box(slider_x + 6, beam_y - 9, 26, 5, 1.0), metal(rng, CHROME, polish=0.5), lift=-1)
    for k in range(9):
        canvas.draw(box(slider_x + 6 + (k - 4) * 5.6, beam_y - 9, 0.5, 3.0), ink, lift=-0.2)
    canvas.draw(
        capsule(slider_x - 38, beam_y + 10, slider_x - 42, 66, 13.0, 3.0),
        polished,
        lift=5.0,
        bevel=2.0,
    )
    canvas.draw(
        capsule(slider_x - 38, beam_y - 10, slider_x - 44, -66, 7.0, 2.0),
        polished,
        lift=4.0,
        bevel=2.0,
    )
    canvas.draw(disc(slider_x + 30, beam_y + 26, 7.0), satin, lift=6.0, bevel=3.0)
    canvas.scatter_wear(rng, int(rng.integers(0, 8)), 0.6)
    return canvas.bake(thickness=12.0)


def screwdriver(rng: np.random.Generator) -> Texture:
    """Matte plastic handle with grip flutes, chrome shaft, ground flat tip (mixed)."""
    scale = rng.uniform(0.9, 1.08)
    length = 360 * scale
    half_l = length / 2
    grip = rng.uniform(18, 23)
    handle_len = rng.uniform(115, 140) * scale
    canvas = Canvas(int(length) + 12, int(2 * grip) + 14)
    paint = matte(rng, _HANDLE_PAINTS[int(rng.integers(len(_HANDLE_PAINTS)))], gloss=0.04)
    end = -half_l + handle_len
    canvas.draw(
        capsule(-half_l + grip, 0, end - grip * 0.4, 0, grip, grip * 0.85),
        paint,
        lift=16.0,
        bevel=14.0,
    )
    for k in (-2, -1, 0, 1, 2):
        y = k * grip * 0.34
        canvas.draw(
            box(-half_l + handle_len / 2, y, handle_len * 0.32, 1.2), None, lift=-1.5, bevel=1.2
        )
    chrome = metal(rng, CHROME, polish=0.9)
    canvas.draw(
        box(end - grip * 0.2, 0, grip * 0.3, grip * 0.55, 2.0), chrome, lift=10.0, bevel=6.0
    )
    shaft = rng.uniform(4.0, 5.5)
    canvas.draw(capsule(end, 0, half_l - 14, 0, shaft, shaft), chrome, lift=shaft, bevel=shaft)
    blade = metal(rng, STEEL, polish=0.8)
    tip = box(half_l - 8, 0, 8, shaft * 1.25, 0.8)
    canvas.draw(tip, blade, lift=2.0, bevel=1.5)
    canvas.brush(tip, rng, 0.08)
    canvas.scatter_wear(rng, int(rng.integers(0, 8)), 0.6)
    return canvas.bake(thickness=18.0)
