"""The default encoder: MiniLM plus a lexical code for instructions, the photometric descriptor
for photos.

It needs no vision weights, runs on a CPU at a few milliseconds per photo and sees what the
scanner settings depend on (the reflectance of the surface through the room light), where a
generic vision-language model mostly sees what the object is.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image

from scanhd.arrays import FloatArray
from scanhd.encoders.lexical import DEFAULT_LEXICAL_DIM, LEXICAL_VERSION, lexical_features
from scanhd.encoders.photometric import HEIGHT as DESCRIPTOR_HEIGHT
from scanhd.encoders.photometric import WIDTH as DESCRIPTOR_WIDTH
from scanhd.encoders.photometric import PhotometricDescriptor
from scanhd.encoders.text import MiniLMTextEncoder


class LiteEncoder:
    """:class:`~scanhd.encoders.base.Encoder` named ``lite``.

    Photos -> ``(n, PhotometricDescriptor().dim)``; instructions -> ``(n, 384 + lexical_dim)``:
    the MiniLM sentence embedding, then the instruction's lexical hypervector
    (:func:`~scanhd.encoders.lexical.lexical_features`), each of unit norm.

    Args:
        text_model_dir: a sentence-transformers directory; the bundled MiniLM by default.
        text_batch_size: instructions per forward pass.
        text_threads: torch threads while embedding instructions; ``None`` keeps the process
            setting.
        lexical_dim: dimensions of the lexical hypervector; 0 leaves it out.
    """

    def __init__(
        self,
        *,
        text_model_dir: str | Path | None = None,
        text_batch_size: int = 64,
        text_threads: int | None = 1,
        lexical_dim: int = DEFAULT_LEXICAL_DIM,
    ) -> None:
        self.lexical_dim = lexical_dim
        self.descriptor = PhotometricDescriptor()
        self.text = MiniLMTextEncoder(
            text_model_dir, batch_size=text_batch_size, threads=text_threads
        )

    @property
    def name(self) -> str:
        return "lite"

    @property
    def image_dim(self) -> int:
        return self.descriptor.dim

    @property
    def text_dim(self) -> int:
        return self.text.dim + self.lexical_dim

    @property
    def text_blocks(self) -> tuple[int, ...]:
        """Widths of the parts of a text embedding: MiniLM, then the lexical hypervector."""
        return (self.text.dim, self.lexical_dim) if self.lexical_dim else (self.text.dim,)

    @property
    def decode_size(self) -> tuple[int, int]:
        """The photometric descriptor's 160x120 grid: a 640x480 JPEG comes out of its decoder at
        that size (scaled by a quarter as it is decoded)."""
        return (DESCRIPTOR_WIDTH, DESCRIPTOR_HEIGHT)

    def fingerprint(self) -> str:
        lexical = f":{LEXICAL_VERSION}-{self.lexical_dim}" if self.lexical_dim else ""
        # The decode size is part of it: the descriptor reads what decoding at that size gives.
        width, height = self.decode_size
        photo = f"{self.descriptor.version}@{width}x{height}"
        return f"lite:{photo}:{self.text.fingerprint()}{lexical}"

    def load(self) -> None:
        """Load the text model now rather than on the first instruction."""
        self.text.load()

    def encode_images(self, images: Sequence[Image.Image]) -> FloatArray:
        """``(n,)`` photos -> ``(n, image_dim)`` float32."""
        return self.descriptor.describe_batch(images)

    def encode_texts(self, texts: Sequence[str]) -> FloatArray:
        """``(n,)`` instructions -> ``(n, text_dim)`` float32, each part of unit norm."""
        semantic = self.text.encode(texts)
        if not self.lexical_dim:
            return semantic
        return np.concatenate([semantic, lexical_features(texts, self.lexical_dim)], axis=1)
