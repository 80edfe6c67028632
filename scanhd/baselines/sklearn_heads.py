"""One independent scikit-learn classifier per parameter."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from scanhd.arrays import FloatArray, IntArray
from scanhd.baselines.base import level_widths


class SklearnHeads:
    """P clones of a probabilistic scikit-learn classifier, one per parameter.

    BLAS runs single-threaded inside: the products of lbfgs and of brute-force neighbours over a
    few hundred features are too small for threads to pay, and on two cores a threaded BLAS was
    five times slower than one thread (more still when another process held a core).

    Args:
        make: builds a fresh classifier with ``fit`` and ``predict_proba``.
    """

    def __init__(self, make: Callable[[], Any]) -> None:
        self.make = make

    def fit(self, inputs: FloatArray, targets: IntArray) -> SklearnHeads:
        """``(n, d)`` inputs, ``(n, P)`` level indices -> self."""
        self.widths_ = level_widths(targets)
        with threadpool_limits(1, user_api="blas"):
            self.models_ = [
                self.make().fit(inputs, targets[:, k]) for k in range(len(self.widths_))
            ]
        return self

    def scores(self, inputs: FloatArray) -> list[FloatArray]:
        """Per parameter, ``(n, k_p)`` class probabilities, column ``j`` for level ``j``."""
        blocks = []
        with threadpool_limits(1, user_api="blas"):
            for model, width in zip(self.models_, self.widths_, strict=True):
                # A level missing from training has no column in predict_proba; it scores 0.
                block = np.zeros((inputs.shape[0], width), dtype=np.float32)
                block[:, model.classes_] = model.predict_proba(inputs)
                blocks.append(block)
        return blocks
