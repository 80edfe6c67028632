"""Encoders: photos and instructions -> fixed-size embeddings.

``lite`` (the default) pairs MiniLM sentence embeddings with a weight-free photometric
descriptor; ``clip`` runs a local open_clip checkpoint for both. Heavy libraries (torch,
transformers, open_clip) are imported only when a model loads.
"""

from __future__ import annotations

from pathlib import Path

from scanhd.arrays import FloatArray
from scanhd.encoders.base import Encoder
from scanhd.encoders.cache import EmbeddingCache
from scanhd.encoders.clip import ClipEncoder
from scanhd.encoders.lite import LiteEncoder
from scanhd.encoders.photometric import PhotometricDescriptor
from scanhd.encoders.text import MiniLMTextEncoder
from scanhd.errors import EncoderUnavailableError

ENCODER_NAMES = ("lite", "clip")
DEFAULT_CLIP_MODEL = "ViT-B-32"

__all__ = [
    "DEFAULT_CLIP_MODEL",
    "ENCODER_NAMES",
    "ClipEncoder",
    "EmbeddingCache",
    "Encoder",
    "FloatArray",
    "LiteEncoder",
    "MiniLMTextEncoder",
    "PhotometricDescriptor",
    "build_encoder",
]


def build_encoder(
    name: str = "lite",
    *,
    clip_model: str | None = None,
    clip_checkpoint: str | Path | None = None,
) -> Encoder:
    """The encoder called ``name``.

    ``clip`` needs ``clip_checkpoint``, a local weights file, and takes ``clip_model``, an
    open_clip architecture name or a model-config JSON path (``ViT-B-32`` by default).
    Raises :class:`EncoderUnavailableError` for an unknown name, for CLIP options given to
    another encoder and for a CLIP encoder without a checkpoint.
    """
    if name == "lite":
        if clip_model is not None or clip_checkpoint is not None:
            raise EncoderUnavailableError(
                "clip_model and clip_checkpoint only apply to the clip encoder, not to lite"
            )
        return LiteEncoder()
    if name == "clip":
        if clip_checkpoint is None:
            raise EncoderUnavailableError(
                "the clip encoder needs a local checkpoint file (clip_checkpoint); weights "
                "are never downloaded"
            )
        return ClipEncoder(clip_model or DEFAULT_CLIP_MODEL, clip_checkpoint)
    raise EncoderUnavailableError(
        f"unknown encoder {name!r}; choose one of {', '.join(ENCODER_NAMES)}"
    )
