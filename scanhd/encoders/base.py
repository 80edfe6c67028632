"""The contract every multimodal encoder fulfils.

An encoder turns photos and instructions into fixed-size float embeddings. The hypervector
layers above it only see arrays, so any encoder that fulfils this protocol can be swapped in;
its :meth:`fingerprint` is saved with every model so that a model is never used with an
encoder other than the one it was trained with.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

from PIL import Image

from scanhd.arrays import FloatArray


@runtime_checkable
class Encoder(Protocol):
    """Maps photos and instructions to embeddings.

    ``encode_images`` returns shape ``(n, image_dim)`` and ``encode_texts`` shape
    ``(n, text_dim)``, both float32 and deterministic for the same input.
    """

    @property
    def name(self) -> str:
        """Short identifier, for example ``lite`` or ``clip``."""
        ...

    @property
    def image_dim(self) -> int:
        """Length of one image embedding."""
        ...

    @property
    def text_dim(self) -> int:
        """Length of one text embedding."""
        ...

    @property
    def decode_size(self) -> tuple[int, int]:
        """The smallest upright ``(width, height)`` a photo is decoded to for this encoder.

        Its input size: larger photos are reduced while they are decoded, to no less than it
        (``min_size`` of :func:`scanhd.images.decode_image`), so the encoder's own resize
        starts from at most twice its input.
        """
        ...

    def fingerprint(self) -> str:
        """A string that changes whenever the embeddings this encoder produces would change."""
        ...

    def encode_images(self, images: Sequence[Image.Image]) -> FloatArray:
        """Embed RGB photos: ``(n,)`` images -> ``(n, image_dim)``."""
        ...

    def encode_texts(self, texts: Sequence[str]) -> FloatArray:
        """Embed instructions: ``(n,)`` strings -> ``(n, text_dim)``."""
        ...
