"""Generic room-light changes of a photo, for training the photo reader.

A plant's camera meets room lights that no training photo was taken under. Each training photo
can therefore also enter the photo reader's fit under a few random light changes of the kind
any room makes, none of them modelled on a particular lighting:

- a global gain (a brighter or dimmer room),
- a colour-temperature cast (red against blue) and a small green tint,
- a smooth directional ramp of the light across the frame (a lamp off to one side),
- a change of the camera's gamma,
- sensor read noise, which a dim room makes visible.

The gain, cast and ramp multiply the linear light (the photo's display values to the power
2.2), noise is added there, the camera clips at white and the result is encoded back with the
perturbed gamma. ``strength`` scales every range at once (0 leaves the photo as it is).

A change is drawn from a generator seeded by the photo's content hash and the variant's index,
so the same photo gets the same variants in any order and in any process, and a model trained
with them can be trained again to the same arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from PIL import Image

# Part of the cache key of relit embeddings: bump it whenever a computation below changes.
RELIGHTING_VERSION = "relighting-1"

DISPLAY_GAMMA = 2.2
LOG_GAIN = (-2.0, 0.5)
"""Range of the log gain at strength 1: from about 1/7 of the light to 1.6 times it."""
CAST = 0.15
"""Largest log gain of red over blue (and blue over red) at strength 1."""
TINT = 0.05
"""Largest log gain of green at strength 1."""
RAMP = 1.2
"""Largest change of log light from the frame's centre to an edge at strength 1."""
GAMMA = 0.15
"""Largest log change of the camera's gamma at strength 1."""
NOISE = 0.01
"""Largest read noise at strength 1, in linear units of full white."""


@dataclass(frozen=True)
class LightChange:
    """One drawn room-light change (see the module docstring)."""

    log_gain: float
    cast: float
    tint: float
    ramp: float
    ramp_angle: float
    log_gamma: float
    noise: float

    @staticmethod
    def draw(rng: np.random.Generator, strength: float) -> LightChange:
        """A change with every range scaled by ``strength``."""
        return LightChange(
            log_gain=float(rng.uniform(LOG_GAIN[0] * strength, LOG_GAIN[1] * strength)),
            cast=float(rng.uniform(-CAST * strength, CAST * strength)),
            tint=float(rng.uniform(-TINT * strength, TINT * strength)),
            ramp=float(rng.uniform(0.0, RAMP * strength)),
            ramp_angle=float(rng.uniform(0.0, 2 * np.pi)),
            log_gamma=float(rng.uniform(-GAMMA * strength, GAMMA * strength)),
            noise=float(rng.uniform(0.0, NOISE * strength)),
        )

    def apply(self, image: Image.Image, rng: np.random.Generator) -> Image.Image:
        """``image`` under this light, as an 8-bit RGB photo of the same size; ``rng`` draws
        the noise."""
        pixels = np.asarray(image.convert("RGB"), dtype=np.float32) / np.float32(255.0)
        linear = pixels**DISPLAY_GAMMA
        height, width = linear.shape[:2]
        y, x = np.mgrid[-1 : 1 : height * 1j, -1 : 1 : width * 1j]
        direction = np.cos(self.ramp_angle) * x + np.sin(self.ramp_angle) * y
        log_light = (self.log_gain + self.ramp * direction).astype(np.float32)
        channels = np.array([self.cast, self.tint, -self.cast], dtype=np.float32)
        linear *= np.exp(log_light[..., None] + channels)
        linear += rng.standard_normal(linear.shape, dtype=np.float32) * np.float32(self.noise)
        exponent = 1.0 / (DISPLAY_GAMMA * float(np.exp(self.log_gamma)))
        display: NDArray[np.float32] = np.clip(linear, 0.0, 1.0) ** np.float32(exponent)
        return Image.fromarray(np.rint(display * 255.0).astype(np.uint8), "RGB")


def relit_variant(image: Image.Image, digest: bytes, index: int, strength: float) -> Image.Image:
    """Variant ``index`` of ``image`` under a generic light change of ``strength``, seeded by
    ``digest`` (the photo's content hash) and ``index``."""
    rng = np.random.default_rng([int.from_bytes(digest[:8], "little"), index])
    return LightChange.draw(rng, strength).apply(image, rng)
