"""The service's inference: photo embeddings and instructions in, recommendations out.

Cell instructions repeat, and their half of the encoding (the text model, then a
``d_t x D`` projection, the larger part of an answer) depends on the instruction and the
model's encoder alone. So each instruction's embedding is kept for the process and its
projection for the model being served; both are made one instruction at a time, so what a
cache returns is what an uncached call computes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import lru_cache

import numpy as np

from scanhd.arrays import FloatArray
from scanhd.encoders.base import Encoder
from scanhd.hd.encoding import BindingEncoder
from scanhd.intent.encoder import IntentEncoder
from scanhd.recommender import Recommendation, ScanHDRecommender

PROJECTION_CACHE_SIZE = 256
"""Instruction projections kept for the serving model (40 KB each at D = 10,000)."""

Projections = tuple[BindingEncoder | IntentEncoder, Callable[[str], FloatArray]]
"""A fitted encoder and the cached projection of an instruction by it."""


class Inference:
    """Recommendations for batches of pairs, with one process's instruction caches.

    Args:
        encoder: the photo and text encoder the served models were trained with; its
            ``encode_texts`` embeds the instructions.
        text_cache_size: instructions whose embeddings are kept (0 keeps none).
        projection_cache_size: instructions whose projections are kept for the model served
            last (0 keeps none); a call with another model starts them afresh.
    """

    def __init__(
        self,
        encoder: Encoder,
        *,
        text_cache_size: int,
        projection_cache_size: int = PROJECTION_CACHE_SIZE,
    ) -> None:
        self._encoder = encoder
        self._embed: Callable[[str], FloatArray] = lru_cache(maxsize=text_cache_size)(
            self._embed_alone
        )
        self._projection_cache_size = projection_cache_size
        self._projections: Projections | None = None

    def embed_instructions(self, instructions: Sequence[str]) -> FloatArray:
        """``(n,)`` instructions -> ``(n, d_t)`` embeddings, kept for the next call."""
        if not instructions:
            return np.zeros((0, self._encoder.text_dim), dtype=np.float32)
        return np.concatenate([self._embed(text) for text in instructions])

    def recommend(
        self,
        recommender: ScanHDRecommender,
        image_embeddings: FloatArray,
        instructions: Sequence[str],
    ) -> list[Recommendation]:
        """``(n, d_o)`` photo embeddings and ``(n,)`` instructions -> ``n`` recommendations.

        The same as ``recommender.recommend(image_embeddings, text_embeddings)`` with the
        instructions' embeddings, except that each instruction is projected on its own (the
        answers to one pair are exactly that call's). The projections are kept per fitted
        encoder of ``recommender`` (they depend on nothing else), so a model with another
        encoder, this one refitted included, never reads the projections of the one before.
        """
        encoder = recommender.encoder_
        projections = self._projections
        if projections is None or projections[0] is not encoder:
            projections = (encoder, self._projection_cache(encoder))
            self._projections = projections  # a call with the model before swaps it back
        project = projections[1]
        text_part = (
            np.concatenate([project(text) for text in instructions])
            if instructions
            else encoder.project_texts(self.embed_instructions(instructions))
        )
        hypervectors = encoder.combine(encoder.project_images(image_embeddings), text_part)
        return recommender.recommend_from_scores(recommender.scores_from_hypervectors(hypervectors))

    def _projection_cache(
        self, encoder: BindingEncoder | IntentEncoder
    ) -> Callable[[str], FloatArray]:
        def project(text: str) -> FloatArray:
            projection = encoder.project_texts(self._embed(text))
            projection.setflags(write=False)
            return projection

        return lru_cache(maxsize=self._projection_cache_size)(project)

    def _embed_alone(self, instruction: str) -> FloatArray:
        """``(1, d_t)``, read-only, as it is shared by every call that asks for it."""
        embedding = self._encoder.encode_texts([instruction])
        embedding.setflags(write=False)
        return embedding
