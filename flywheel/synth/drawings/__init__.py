"""One drawing per object of the default world, each varied per instance by its generator."""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from flywheel.knowledge import OBJECTS, ObjectSpec
from flywheel.synth.canvas import Texture
from flywheel.synth.drawings import blocks, boards, cooling, packages, phones, tools

Drawing = Callable[[np.random.Generator], Texture]

DRAWINGS: Mapping[str, Drawing] = {
    "phone_glossy": phones.glossy_phone,
    "phone_matte": phones.matte_phone,
    "pcb_green": boards.green_pcb,
    "pcb_blue": boards.blue_pcb,
    "pcb_black_dense": boards.dense_black_pcb,
    "gpu_heatsink": cooling.gpu_cooler,
    "gpu_board": boards.gpu_board,
    "ic_qfp": packages.qfp,
    "ic_bga": packages.bga,
    "wrench_chrome": tools.wrench,
    "pliers_black": tools.pliers,
    "caliper_aluminium": tools.caliper,
    "screwdriver_steel": tools.screwdriver,
    "gauge_block_ceramic": blocks.gauge_block,
    "step_block_steel": blocks.step_block,
    "block_anodized_black": blocks.anodized_block,
}
assert set(DRAWINGS) == {obj.id for obj in OBJECTS}, "every object needs exactly one drawing"


def draw_object(obj: ObjectSpec, rng: np.random.Generator) -> Texture:
    """A new instance of ``obj``, drawn and baked."""
    return DRAWINGS[obj.id](rng)
