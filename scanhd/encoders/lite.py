"""The default encoder: MiniLM for instructions, the photometric descriptor for photos.

It needs no vision weights, runs on a CPU at a few milliseconds per photo and sees what the
scanner settings depend on (the reflectance of the surface through the room light), where a
generic vision-language model mostly sees what the object is.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from PIL import Image

from scanhd.encoders.base import FloatArray
from scanhd.encoders.photometric import PhotometricDescriptor
from scanhd.encoders.text import MiniLMTextEncoder


class LiteEncoder:
    """:class:`~scanhd.encoders.base.Encoder` named ``lite``.

    Photos -> ``(n, PhotometricDescriptor().dim)``; instructions -> ``(n, 384)``.

    Args:
        text_model_dir: a sentence-transformers directory; the bundled MiniLM by default.
        text_batch_size: instructions per forward pass.
        text_threads: torch threads while embedding instructions; ``None`` keeps the process
            setting.
    """

    def __init__(
        self,
        *,
        text_model_dir: str | Path | None = None,
        text_batch_size: int = 64,
        text_threads: int | None = 1,
    ) -> None:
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
        return self.text.dim

    def fingerprint(self) -> str:
        return f"lite:{self.descriptor.version}:{self.text.fingerprint()}"

    def load(self) -> None:
        """Load the text model now rather than on the first instruction."""
        self.text.load()

    def encode_images(self, images: Sequence[Image.Image]) -> FloatArray:
        """``(n,)`` photos -> ``(n, image_dim)`` float32."""
        return self.descriptor.describe_batch(images)

    def encode_texts(self, texts: Sequence[str]) -> FloatArray:
        """``(n,)`` instructions -> ``(n, 384)`` float32 with unit rows."""
        return self.text.encode(texts)
