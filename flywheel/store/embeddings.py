"""Embeddings of stored samples: photos (kept on the sample once computed), their relit
variants (kept in the embedding cache) and instructions."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from PIL import Image
from sqlalchemy.orm import Session

from flywheel.store.models import Sample
from flywheel.store.photos import PhotoStore
from scanhd.arrays import FloatArray
from scanhd.encoders.base import Encoder
from scanhd.encoders.cache import EmbeddingCache
from scanhd.images import decode_image

TEXT_CACHE_LIMIT = 50_000
"""Distinct instructions a text-embedding cache keeps (about 75 MB of MiniLM vectors)."""


def image_embeddings(
    session: Session, rows: Sequence[Sample], encoder: Encoder, photos: PhotoStore
) -> FloatArray:
    """Stored photo embeddings ``(n, d_o)``; computed for samples that have none.

    A computed embedding is set on its sample and kept when the caller's transaction commits;
    committing is the caller's decision (a check runs inside a verdict's transaction).
    """
    for row in rows:
        if row.image_embedding is None:
            data, _ = photos.read(session, row.photo_sha256, sample_id=row.id)
            image = decode_image(data, min_size=encoder.decode_size)
            embedding = encoder.encode_images([image])[0]
            row.image_embedding = embedding.astype(np.float32).tobytes()
    if not rows:
        return np.zeros((0, encoder.image_dim), dtype=np.float32)
    return np.stack([np.frombuffer(row.image_embedding or b"", dtype=np.float32) for row in rows])


def relit_image_embeddings(
    session: Session,
    photo_sha256s: Sequence[str],
    cache: EmbeddingCache,
    photos: PhotoStore,
    count: int,
    strength: float,
) -> FloatArray:
    """Stored photos ``(n,)`` under ``count`` generic room-light changes of ``strength``
    ``(n, count, d_o)`` (:meth:`~scanhd.encoders.cache.EmbeddingCache.embed_relit_photos`): a
    photo is read from the store only when one of its variants is not cached yet."""

    def decode(digest: bytes) -> Image.Image:
        data, _ = photos.read(session, digest.hex())
        return decode_image(data, min_size=cache.encoder.decode_size)

    digests = [bytes.fromhex(sha256) for sha256 in photo_sha256s]
    return cache.embed_relit_photos(digests, decode, count, strength)


def text_embeddings(
    encoder: Encoder, instructions: Sequence[str], cache: dict[str, FloatArray] | None = None
) -> FloatArray:
    """Instruction embeddings ``(n, d_t)``, each distinct instruction encoded once.

    With ``cache``, instructions seen before are not encoded again (a plant's instructions
    repeat); the cache is emptied when it holds :data:`TEXT_CACHE_LIMIT` of them.
    """
    known = cache if cache is not None else {}
    missing = sorted(set(instructions) - set(known))
    if missing:
        if len(known) + len(missing) > TEXT_CACHE_LIMIT:
            known.clear()
        known.update(zip(missing, encoder.encode_texts(missing), strict=True))
    if not instructions:
        return np.zeros((0, encoder.text_dim), dtype=np.float32)
    return np.stack([known[text] for text in instructions]).astype(np.float32, copy=False)
