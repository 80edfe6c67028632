"""The contract every baseline fulfils, and the checks they share.

A baseline sees exactly what ScanHD sees: the photo and instruction embeddings of a split, plus
the raw instruction strings (the lookup rule needs them), and predicts one level index per
parameter in profile order, like :meth:`scanhd.recommender.ScanHDRecommender.predict`.

Baselines follow scikit-learn conventions: ``__init__`` only stores hyperparameters, learned
state ends in ``_``, ``fit`` starts from scratch and ``predict`` before ``fit`` raises
:class:`~scanhd.errors.NotFittedError`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from scanhd.arrays import FloatArray, IntArray
from scanhd.errors import NotFittedError
from scanhd.intent.annotations import Annotations

Modality = Literal["image", "text", "both"]
"""Which embeddings a classifier reads: the photo's, the instruction's, or both concatenated."""


@dataclass(frozen=True)
class Features:
    """Everything a baseline may look at for ``n`` photo-instruction pairs.

    Attributes:
        images: ``(n, d_o)`` float32 photo embeddings.
        texts: ``(n, d_t)`` float32 instruction embeddings.
        instructions: the ``n`` raw instruction strings.
        annotations: the samples' slots, object and surface, for the methods that learn to
            read them (training targets only; never looked at to predict).
    """

    images: FloatArray
    texts: FloatArray
    instructions: tuple[str, ...]
    annotations: Annotations | None = None

    def __post_init__(self) -> None:
        n = len(self.instructions)
        for label, array in (("images", self.images), ("texts", self.texts)):
            if array.ndim != 2 or array.shape[0] != n:
                raise ValueError(
                    f"{label} must have shape ({n}, d) to match {n} instructions, got {array.shape}"
                )

    def __len__(self) -> int:
        return len(self.instructions)

    def select(self, rows: IntArray) -> Features:
        """The pairs at ``rows`` (a split's indices), in that order."""
        return Features(
            self.images[rows],
            self.texts[rows],
            tuple(self.instructions[i] for i in rows),
            None if self.annotations is None else self.annotations.select(rows),
        )

    def matrix(self, modality: Modality) -> FloatArray:
        """The embeddings of one modality: ``(n, d_o)``, ``(n, d_t)`` or ``(n, d_o + d_t)``."""
        if modality == "image":
            return self.images.astype(np.float32, copy=False)
        if modality == "text":
            return self.texts.astype(np.float32, copy=False)
        return np.concatenate([self.images, self.texts], axis=1).astype(np.float32, copy=False)


class Method(Protocol):
    """A parameter recommender evaluated side by side with ScanHD."""

    name: str
    """The key of the method in evaluation reports."""

    def fit(self, features: Features, targets: IntArray) -> Method:
        """Reset and train on ``n`` pairs with level indices ``(n, P)`` int64 -> self."""
        ...

    def predict(self, features: Features) -> IntArray:
        """Level indices ``(n, P)`` int64, each within the levels seen in training."""
        ...


class Heads(Protocol):
    """One scorer per parameter over a shared input matrix.

    ``scores`` returns P blocks ``(n, k_p)`` whose column ``j`` is level ``j``, where ``k_p`` is
    one more than the highest level seen in training; higher is better. Probabilistic heads
    return class probabilities, which late fusion relies on.
    """

    def fit(self, inputs: FloatArray, targets: IntArray) -> Heads: ...

    def scores(self, inputs: FloatArray) -> list[FloatArray]: ...


def check_targets(targets: IntArray, n: int) -> IntArray:
    """Targets as int64 ``(n, P)`` level indices; raises ``ValueError`` otherwise."""
    array = np.asarray(targets)
    if array.ndim != 2 or array.shape[0] != n or array.shape[1] == 0:
        raise ValueError(f"targets must have shape ({n}, P) with P >= 1, got {array.shape}")
    if not np.issubdtype(array.dtype, np.integer) or (array.size and array.min() < 0):
        raise ValueError("targets must be non-negative integer level indices")
    return array.astype(np.int64, copy=False)


def level_widths(targets: IntArray) -> list[int]:
    """Per parameter, the number of score columns: one more than the highest level seen."""
    return [int(width) for width in targets.max(axis=0) + 1]


def check_fitted(method: object, attribute: str, name: str) -> None:
    """Raise :class:`NotFittedError` unless ``method`` has learned ``attribute``."""
    if not hasattr(method, attribute):
        raise NotFittedError(f"baseline '{name}' is not fitted; call fit() before predict()")
