"""The GPU cooler: a block of polished fins crossed by heat pipes, with a fan and a PCIe tab."""

from __future__ import annotations

import numpy as np

from flywheel.synth.canvas import Canvas, Texture, box, capsule, disc, ring
from flywheel.synth.drawings.parts import gold_fingers
from flywheel.synth.finishes import CHROME, COPPER, NICKEL, black, metal, solder_mask


def gpu_cooler(rng: np.random.Generator) -> Texture:
    """Fins dominate the view, so the object reads as specular; the fan hub is dark."""
    scale = rng.uniform(0.93, 1.06)
    length, width = 370 * scale, 150 * scale * rng.uniform(0.95, 1.05)
    half_l, half_w = length / 2, width / 2
    canvas = Canvas(int(length) + 10, int(width) + 26)
    tab_y = half_w + 4
    canvas.draw(
        box(-half_l * 0.1, tab_y, length * 0.3, 7, 1.0), solder_mask(rng, (0.05, 0.2, 0.08))
    )
    gold_fingers(canvas, rng, -half_l * 0.1, tab_y + 1, length * 0.55, 10.0)

    plate = metal(rng, NICKEL, polish=0.85)
    canvas.draw(box(0, 0, half_l, half_w, 5.0), plate, lift=6.0, bevel=2.0)
    fan_x = half_l - half_w * 0.95
    fin = metal(rng, NICKEL, polish=0.9)
    gap = metal(rng, NICKEL, polish=0.35)
    pitch = rng.uniform(5.0, 6.5)
    fin_end = fan_x - half_w * 0.85
    canvas.draw(
        box((-half_l + 8 + fin_end) / 2, 0, (fin_end + half_l - 8) / 2, half_w - 6), gap, lift=-3
    )
    u = -half_l + 8 + pitch / 2
    while u < fin_end:
        canvas.draw(box(u, 0, pitch * 0.22, half_w - 7), fin, lift=7.0, bevel=1.2)
        u += pitch
    canvas.brush(box(0, 0, half_l, half_w), rng, 0.04)

    pipe_metals = (CHROME, NICKEL, COPPER)
    pipe = metal(rng, pipe_metals[int(rng.integers(len(pipe_metals)))], polish=0.92)
    pipes = int(rng.integers(2, 5))
    for k in range(pipes):
        y = (k - (pipes - 1) / 2) * (width * 0.6 / max(pipes - 1, 1))
        canvas.draw(capsule(-half_l + 14, y, fin_end + 10, y, 5.0, 5.0), pipe, lift=7.0, bevel=5.0)

    shroud = black(rng, sheen=0.04)
    radius = half_w * 0.88
    canvas.draw(ring(fan_x, 0, radius + 4, radius), shroud, lift=9.0, bevel=2.0)
    blade = black(rng, sheen=0.045, tone=0.04)
    blades = int(rng.integers(7, 11))
    twist = rng.uniform(0, np.pi)
    for k in range(blades):
        angle = twist + 2 * np.pi * k / blades
        bx, by = fan_x + np.cos(angle) * radius * 0.6, np.sin(angle) * radius * 0.6
        canvas.draw(box(bx, by, radius * 0.36, 5.0, 3.0, angle + 0.5), blade, lift=5.0, bevel=2.0)
    canvas.draw(disc(fan_x, 0, radius * 0.32), black(rng), lift=7.0, bevel=3.0)

    screw = metal(rng, CHROME)
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * (half_l - 9) if sx < 0 else fin_end + 4, sy * (half_w - 9)
            canvas.draw(disc(x, y, 4.5), screw, lift=3.0, bevel=2.5)
            canvas.draw(box(x, y, 3.2, 0.6), None, lift=-1.0)
    canvas.scatter_wear(rng, int(rng.integers(0, 6)), 0.6)
    return canvas.bake(thickness=40.0)
