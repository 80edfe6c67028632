"""Surface finishes: how a material returns light, by surface class.

A finish is a diffuse albedo, a sharp mirror reflectance (coloured for gold or copper) and a
blurred gloss. The classes of the knowledge base map onto them physically: specular finishes
are mostly mirror with little diffuse light, neutral ones matte with mid albedo, dark ones
matte with low albedo; a mixed region is drawn as neighbouring finishes of both kinds.
Every factory takes the instance's generator, so no two instances look exactly alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Colour = tuple[float, float, float]

CHROME: Colour = (0.86, 0.87, 0.9)
STEEL: Colour = (0.72, 0.74, 0.76)
NICKEL: Colour = (0.74, 0.72, 0.66)
ALUMINIUM: Colour = (0.8, 0.81, 0.83)
GOLD: Colour = (0.9, 0.68, 0.3)
COPPER: Colour = (0.86, 0.5, 0.34)
TIN: Colour = (0.78, 0.78, 0.76)


@dataclass(frozen=True)
class Finish:
    """Linear reflectances of one material."""

    albedo: Colour
    mirror: Colour
    gloss: float


def vary(colour: Colour, rng: np.random.Generator, amount: float = 0.08) -> Colour:
    """``colour`` with an instance tint: each channel scaled by up to ``amount`` either way."""
    scale = 1.0 + rng.uniform(-amount, amount, 3)
    brightness = 1.0 + rng.uniform(-amount, amount)
    r, g, b = (float(c) for c in np.clip(np.asarray(colour) * scale * brightness, 0.0, 1.0))
    return (r, g, b)


def shade(colour: Colour, factor: float) -> Colour:
    """``colour`` scaled by ``factor`` (lighter above 1), each channel kept within 0..1."""
    r, g, b = (min(max(c * factor, 0.0), 1.0) for c in colour)
    return (r, g, b)


def metal(rng: np.random.Generator, tint: Colour = CHROME, polish: float = 0.88) -> Finish:
    """Polished metal: a mirror tinted by the metal, very little diffuse light."""
    strength = polish * float(rng.uniform(0.93, 1.05))
    mirror = vary(tint, rng, 0.03)
    albedo = vary((0.05, 0.05, 0.05), rng, 0.2)
    r, g, b = (min(c * strength, 0.98) for c in mirror)
    return Finish(albedo=albedo, mirror=(r, g, b), gloss=0.06)


def glass(rng: np.random.Generator, body: Colour) -> Finish:
    """A glossy dark coat or glass over a coloured body: a strong neutral mirror."""
    strength = float(rng.uniform(0.5, 0.62))
    return Finish(albedo=vary(body, rng, 0.1), mirror=(strength,) * 3, gloss=0.05)


def matte(rng: np.random.Generator, colour: Colour, gloss: float = 0.03) -> Finish:
    """Matte paint, plastic, ceramic or bead-blasted metal of mid albedo."""
    return Finish(albedo=vary(colour, rng), mirror=(0.0, 0.0, 0.0), gloss=gloss)


def black(rng: np.random.Generator, sheen: float = 0.03, tone: float = 0.035) -> Finish:
    """Black oxide, anodizing, epoxy or rubber: low albedo and a faint satin sheen."""
    level = tone * float(rng.uniform(0.8, 1.2))
    return Finish(
        albedo=vary((level, level, level * 1.05), rng, 0.1), mirror=(0.0,) * 3, gloss=sheen
    )


def solder_mask(rng: np.random.Generator, colour: Colour) -> Finish:
    """The lacquer of a circuit board: coloured, semi-gloss, no mirror."""
    return Finish(albedo=vary(colour, rng, 0.1), mirror=(0.0, 0.0, 0.0), gloss=0.07)
