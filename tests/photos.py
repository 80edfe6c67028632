"""Encoded test photos: random pixels, so each seed gives different bytes."""

from __future__ import annotations

import io

import numpy as np
from PIL import Image


def encoded(
    fmt: str = "JPEG", size: tuple[int, int] = (64, 48), mode: str = "RGB", seed: int = 0
) -> bytes:
    """A ``size`` (width, height) photo of random pixels in format ``fmt``."""
    rng = np.random.default_rng(seed)
    width, height = size
    shape = (height, width, 3) if mode == "RGB" else (height, width)
    pixels = rng.integers(0, 256, size=shape, dtype=np.uint8)
    buffer = io.BytesIO()
    Image.fromarray(pixels, mode=mode).save(buffer, format=fmt)
    return buffer.getvalue()
