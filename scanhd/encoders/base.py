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

DECODE_MARGIN = 4
"""Photos are decoded to at least this many times an encoder's input size each way.

The photos the models are trained on (640x480, four times the photometric grid) then decode
exactly as at full size, so their cached embeddings and the trained models stay valid, while a
40 MP photo still decodes at an eighth of its size.
"""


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

        Its input size times :data:`DECODE_MARGIN`; larger photos are reduced while they are
        decoded (``min_size`` of :func:`scanhd.images.decode_image`).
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
