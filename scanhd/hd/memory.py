"""Associative memory of class hypervectors, trained OnlineHD-style.

One memory per scanner parameter. Training has two stages (paper section 4.4):

- adaptive single pass: ``C_y += step * (1 - cos(h, C_y)) * h`` for every sample, so a sample
  that the class already represents well adds little and common patterns do not saturate it;
- error-driven refinement epochs: a sample whose true class does not lead every rival by at
  least ``margin`` reinforces the true class and is subtracted from each rival within the
  margin, each weighted by ``1 - cos``. With ``margin = 0`` a sample is updated exactly when the
  paper's rule updates it (on misclassification), and with two rivals at most it differs from
  the paper only when both outscore the truth; a small positive margin keeps sharpening
  boundaries that the training data already satisfies, which measurably helps on unseen keys
  (see the evaluation report).

Every update is scaled by :data:`STEP`; the cosines do not depend on that scale.

Inference is the cosine-similarity argmax over the class hypervectors.
"""

from __future__ import annotations

from copy import copy

import numpy as np

from scanhd.arrays import FloatArray, IntArray
from scanhd.errors import NotFittedError
from scanhd.hd.ops import cosine_similarity, row_norms

DEFAULT_MARGIN = 0.15
"""How far the true class must lead every rival; chosen in "The projection encoding, in the
order it was made" and checked again in "The slots encoding: what was measured and chosen"
(docs/experiments.md)."""
STEP = 0.05
"""The scale of every update. Class hypervectors start at zero and every update is this step
times a function of cosines, so another step would scale every class hypervector and change no
answer; it stays at the value every saved model was trained with, so that what a saved model
learns later weighs as much as what it learned before."""


class AssociativeMemory:
    """Class hypervectors ``prototypes_`` ``(n_classes, D)`` over classes ``0..n_classes-1``.

    Args:
        n_classes: number of classes (the parameter's levels).
        epochs: refinement epochs that :meth:`fit` runs after the single pass.
        batch_size: samples whose similarities are computed against the same prototypes before
            their updates are applied; 1 is the strictly sequential rule, larger is faster.
        margin: how far the true class must lead every rival for a refinement step to leave a
            sample alone.
        seed: seed of the sample order in refinement epochs.
    """

    def __init__(
        self,
        n_classes: int,
        epochs: int = 20,
        batch_size: int = 16,
        margin: float = DEFAULT_MARGIN,
        seed: int = 0,
    ) -> None:
        self.n_classes = n_classes
        self.epochs = epochs
        self.batch_size = batch_size
        self.margin = margin
        self.seed = seed

    def fit(self, hypervectors: FloatArray, labels: IntArray) -> AssociativeMemory:
        """Reset, then single pass plus refinement. ``(n, D)``, ``(n,)`` -> self."""
        self._reset(hypervectors.shape[1])
        self.partial_fit(hypervectors, labels)
        self.refine(hypervectors, labels, self.epochs)
        return self

    def partial_fit(self, hypervectors: FloatArray, labels: IntArray) -> FloatArray:
        """Adaptive single pass over new samples, keeping what was learned before.

        Returns each sample's update weight ``step * (1 - cos)`` ``(n,)``: the sample's recorded
        contribution to its class, which unlearning subtracts again.
        """
        labels = self._check_labels(labels, hypervectors)
        if not hasattr(self, "prototypes_"):
            self._reset(hypervectors.shape[1])
        weights = np.zeros(len(labels), dtype=np.float32)
        for start in range(0, len(labels), self.batch_size):
            batch = slice(start, start + self.batch_size)
            block, block_labels = hypervectors[batch], labels[batch]
            similarity = cosine_similarity(block, self.prototypes_)
            own = similarity[np.arange(len(block_labels)), block_labels]
            weights[batch] = STEP * (1.0 - own)
            self._accumulate(block_labels, weights[batch], block)
        return weights

    def refine(self, hypervectors: FloatArray, labels: IntArray, epochs: int) -> int:
        """Refinement epochs; returns the margin violations of the last epoch.

        Stops early once an epoch has no sample whose true class leads some rival by less than
        ``margin``.
        """
        self._check_fitted()
        labels = self._check_labels(labels, hypervectors)
        rng = np.random.default_rng(self.seed)
        norms = row_norms(hypervectors)[:, None]
        errors = 0
        for _ in range(epochs):
            order = rng.permutation(len(labels))
            errors = 0
            for start in range(0, len(order), self.batch_size):
                index = order[start : start + self.batch_size]
                block, block_labels = hypervectors[index], labels[index]
                similarity = cosine_similarity(block, self.prototypes_, norms[index])
                rows_all = np.arange(len(block_labels))
                own = similarity[rows_all, block_labels]
                # Every rival within the margin is pushed away, not only the strongest: a
                # view that two levels both crowd would otherwise need two epochs to clear.
                close = own[:, None] - similarity < self.margin
                close[rows_all, block_labels] = False
                violated = close.any(axis=1)
                if not violated.any():
                    continue
                errors += int(violated.sum())
                rows = np.flatnonzero(violated)
                truth = block_labels[rows]
                reinforce = STEP * (1.0 - similarity[rows, truth])
                self._accumulate(truth, reinforce, block[rows])
                pushed_rows, rivals = np.nonzero(close)
                penalise = STEP * (1.0 - similarity[pushed_rows, rivals])
                self._accumulate(rivals, -penalise, block[pushed_rows])
            if errors == 0:
                break
        return errors

    def unlearn(self, hypervectors: FloatArray, labels: IntArray, weights: FloatArray) -> None:
        """Subtract contributions recorded by :meth:`partial_fit`.

        ``hypervectors`` ``(n, D)``, ``labels`` ``(n,)``, ``weights`` ``(n,)``.
        """
        self._check_fitted()
        labels = self._check_labels(labels, hypervectors)
        self._accumulate(labels, -weights, hypervectors)

    def scores(self, hypervectors: FloatArray) -> FloatArray:
        """Cosine similarity to every class: ``(n, D)`` -> ``(n, n_classes)``."""
        self._check_fitted()
        return cosine_similarity(hypervectors, self.prototypes_)

    def predict(self, hypervectors: FloatArray) -> IntArray:
        """Most similar class per sample: ``(n, D)`` -> ``(n,)``."""
        predicted: IntArray = self.scores(hypervectors).argmax(axis=1).astype(np.int64)
        return predicted

    def _accumulate(self, labels: IntArray, weights: FloatArray, block: FloatArray) -> None:
        """``C[labels[i]] += weights[i] * block[i]`` for every row, as one matrix product."""
        coefficients = np.zeros((self.n_classes, len(labels)), dtype=np.float32)
        coefficients[labels, np.arange(len(labels))] = weights
        self.prototypes_ += coefficients @ block

    def untrained(self, dim: int) -> AssociativeMemory:
        """A memory with these hyperparameters and all-zero class hypervectors ``(k, dim)``."""
        memory = copy(self)
        memory._reset(dim)
        return memory

    def _reset(self, dim: int) -> None:
        self.classes_ = np.arange(self.n_classes, dtype=np.int64)
        self.prototypes_ = np.zeros((self.n_classes, dim), dtype=np.float32)

    def _check_fitted(self) -> None:
        if not hasattr(self, "prototypes_"):
            raise NotFittedError("the associative memory is not trained; call fit() first")

    def _check_labels(self, labels: IntArray, hypervectors: FloatArray) -> IntArray:
        labels = np.asarray(labels, dtype=np.int64)
        if labels.shape != (hypervectors.shape[0],):
            raise ValueError(f"expected {hypervectors.shape[0]} labels, got shape {labels.shape}")
        if labels.size and (labels.min() < 0 or labels.max() >= self.n_classes):
            raise ValueError(f"labels must lie in 0..{self.n_classes - 1}")
        return labels
