"""The slots encoding: photo and instruction -> read intent, object and surface -> hypervector.

:class:`IntentEncoder` has the interface of :class:`~scanhd.hd.encoding.BindingEncoder`
(``project_images``, ``project_texts``, ``combine``, ``transform``), so the recommender and the
service's cache of instruction projections treat both alike; what it projects are the readers'
posteriors (:mod:`scanhd.intent.readers`), and what it combines them into is the role-filler
hypervector of :mod:`scanhd.hd.slots`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from scanhd.arrays import FloatArray
from scanhd.hd.encoding import Segment
from scanhd.hd.slots import SlotEncoder
from scanhd.intent.annotations import READ_SLOTS, Annotations
from scanhd.intent.readers import OBJECT, IntentReader, Modalities
from scanhd.splits import key_folds

READER_FOLDS = 5
"""Folds of the out-of-fold readings that the memories are trained on."""


class IntentEncoder:
    """Encode ``(image_embedding, text_embedding)`` pairs through read slots: ``(n, D)``.

    Args:
        dim: hypervector dimensionality ``D``.
        seed: seed of the codebooks.
        modalities: ``both``, or ``image`` / ``text`` alone (the modality ablation).
        relit_views: relit variants of each training photo the photo reader also learns from
            (:class:`~scanhd.intent.readers.IntentReader`).
    """

    def __init__(
        self,
        dim: int = 10_000,
        seed: int = 0,
        modalities: Modalities = "both",
        relit_views: int = 0,
    ) -> None:
        self.dim = dim
        self.seed = seed
        self.modalities = modalities
        self.relit_views = relit_views

    def fit(
        self, image_embeddings: FloatArray, text_embeddings: FloatArray, annotations: Annotations
    ) -> IntentEncoder:
        """Learn the readers from the annotations and draw the codebooks."""
        self.reader_ = self._reader().fit(image_embeddings, text_embeddings, annotations)
        return self.fit_codebooks(self.reader_.sizes())

    def fit_codebooks(self, sizes: Mapping[str, int]) -> IntentEncoder:
        """Draw the codebooks for vocabularies of ``sizes`` without readers: such an encoder only
        encodes given posteriors (:meth:`encode_posteriors`)."""
        self.slots_ = SlotEncoder(self.dim, seed=self.seed).fit(sizes)
        return self

    def fit_transform(
        self, image_embeddings: FloatArray, text_embeddings: FloatArray, annotations: Annotations
    ) -> FloatArray:
        """Fit, and encode the training pairs as a query would be: ``(n, D)``.

        Each training pair is read by readers fitted without its instruction (folds by distinct
        instruction, so the views of a key share a fold). Readers asked about their own
        training instructions answer with a confidence no query meets, and memories trained on
        such hypervectors would trust the read target and object more than they deserve. On
        validation keys of the default world (seeds 0-2) readings out of fold gave 85.6 average
        and 61.5 all-five Exact, readings in sample 84.0 and 62.6.
        """
        self.fit(image_embeddings, text_embeddings, annotations)
        groups = [row.tobytes() for row in np.asarray(text_embeddings, dtype=np.float32)]
        if len(set(groups)) < 2 * READER_FOLDS:
            return self.transform(image_embeddings, text_embeddings)
        folds = key_folds(groups, READER_FOLDS, self.seed)
        sizes = self.reader_.sizes()
        posteriors = {
            name: np.zeros((len(groups), width), np.float32) for name, width in sizes.items()
        }
        for fold in range(READER_FOLDS):
            inside, outside = np.flatnonzero(folds != fold), np.flatnonzero(folds == fold)
            reader = self._reader().fit(
                image_embeddings[inside], text_embeddings[inside], annotations.select(inside)
            )
            read = reader.read(image_embeddings[outside], text_embeddings[outside])
            for name, values in read.items():
                # A fold's reader may not know every value: its columns go where they belong.
                columns = [
                    self.reader_.vocabularies_[name].index(v) for v in reader.vocabularies_[name]
                ]
                posteriors[name][np.ix_(outside, np.asarray(columns, dtype=np.int64))] = values
        return self.slots_.transform(posteriors)

    def _reader(self) -> IntentReader:
        return IntentReader(modalities=self.modalities, relit_views=self.relit_views)

    def project_images(self, image_embeddings: FloatArray) -> FloatArray:
        """``(n, d_o)`` -> ``(n, O)``: the object posterior of each photo."""
        return self.reader_.read_images(image_embeddings)

    def project_texts(self, text_embeddings: FloatArray) -> FloatArray:
        """``(n, d_t)`` -> ``(n, W_t)``: the text posteriors of each instruction."""
        return self.reader_.read_texts(text_embeddings)

    def combine(self, image_part: FloatArray, text_part: FloatArray) -> FloatArray:
        """The two projections -> ``(n, D)`` hypervectors."""
        return self.slots_.transform(self.reader_.combine(image_part, text_part))

    def transform(self, image_embeddings: FloatArray, text_embeddings: FloatArray) -> FloatArray:
        """Encode ``n`` pairs: ``(n, d_o)``, ``(n, d_t)`` -> ``(n, D)``."""
        return self.combine(
            self.project_images(image_embeddings), self.project_texts(text_embeddings)
        )

    def encode_posteriors(self, posteriors: Mapping[str, FloatArray]) -> FloatArray:
        """Hypervectors of given posteriors (the true fields, for the capacity check)."""
        return self.slots_.transform(posteriors)

    def segments(self) -> dict[Segment, tuple[int, int]]:
        """The blocks read from the instruction, from the photo, and the rest, as columns.

        The singles come first in :data:`~scanhd.hd.slots.DEFAULT_SINGLES` order, so the
        instruction's slots are contiguous, then the object, then the surface and the pairs.
        """
        block = self.slots_.block
        singles = self.slots_.singles
        text_end = block * sum(name in READ_SLOTS for name in singles)
        photo_end = text_end + block * (OBJECT in singles)
        return {
            "instruction": (0, text_end),
            "photo": (text_end, photo_end),
            "binding": (photo_end, self.dim),
        }

    def state(self) -> dict[str, np.ndarray]:
        """Learned arrays, for saving."""
        arrays = {f"reader.{k}": v for k, v in self.reader_.state().items()}
        arrays.update({f"codebook.{k}": v for k, v in self.slots_.state().items()})
        return arrays

    def load_state(self, arrays: Mapping[str, np.ndarray]) -> IntentEncoder:
        """Restore the arrays returned by :meth:`state`."""
        self.reader_ = IntentReader(modalities=self.modalities).load_state(
            {k.removeprefix("reader."): v for k, v in arrays.items() if k.startswith("reader.")}
        )
        self.slots_ = SlotEncoder(self.dim, seed=self.seed).load_state(
            {k.removeprefix("codebook."): v for k, v in arrays.items() if k.startswith("codebook.")}
        )
        return self
