"""Single-modality baselines: instruction-only (logistic regression, k-NN) and observation-only."""

from __future__ import annotations

from functools import partial
from typing import Literal

from sklearn.linear_model import LogisticRegression
from sklearn.neighbors import KNeighborsClassifier

from scanhd.arrays import FloatArray, IntArray
from scanhd.baselines.base import Heads
from scanhd.baselines.embedding import EmbeddingClassifier
from scanhd.baselines.mlp import MLPHeads
from scanhd.baselines.sklearn_heads import SklearnHeads

LOGISTIC_C = 1.0
LOGISTIC_MAX_ITER = 1000


def logistic_heads(c: float = LOGISTIC_C, max_iter: int = LOGISTIC_MAX_ITER) -> SklearnHeads:
    """Multinomial L2 logistic regression per parameter (lbfgs, deterministic)."""
    return SklearnHeads(partial(LogisticRegression, C=c, max_iter=max_iter))


class TextLogisticRegression(EmbeddingClassifier):
    """Logistic regression on the standardised instruction embedding.

    Args:
        c: inverse L2 strength, scikit-learn's ``C``.
        max_iter: lbfgs iteration cap.
    """

    name = "text_lr"
    modality = "text"

    def __init__(self, c: float = LOGISTIC_C, max_iter: int = LOGISTIC_MAX_ITER) -> None:
        self.c = c
        self.max_iter = max_iter

    def new_heads(self) -> Heads:
        return logistic_heads(self.c, self.max_iter)


class TextNearestNeighbours(EmbeddingClassifier):
    """Majority vote of the ``k`` training instructions closest in cosine similarity.

    The raw sentence embeddings are compared, not standardised ones: cosine similarity is the
    geometry text encoders are trained for.

    Args:
        k: number of neighbours (fewer when the training split is smaller).
    """

    name = "text_knn"
    modality = "text"
    standardise = False

    def __init__(self, k: int = 5) -> None:
        self.k = k

    def new_heads(self) -> Heads:
        return _NeighbourHeads(self.k)


class _NeighbourHeads(SklearnHeads):
    """k-NN heads whose ``k`` is capped by the number of training rows."""

    def __init__(self, k: int) -> None:
        self.k = k
        super().__init__(self._make)

    def fit(self, inputs: FloatArray, targets: IntArray) -> SklearnHeads:
        self.k_ = min(self.k, inputs.shape[0])
        return super().fit(inputs, targets)

    def _make(self) -> KNeighborsClassifier:
        # Cosine is not a tree metric, so brute force; at n of a few thousand it is fast anyway.
        return KNeighborsClassifier(n_neighbors=self.k_, metric="cosine", algorithm="brute")


class ObservationOnly(EmbeddingClassifier):
    """The photo embedding alone, through a small MLP (default) or logistic regression.

    The MLP is the default, being the stronger of the two where the label must be read through
    lighting that changes the photo but not the label: on synthetic photo embeddings (16 objects x
    4 surfaces x 3 lightings, 256 dimensions, 5,000 rows, a surface whose look changes in the dark)
    it was 0.2 to 2 points more accurate than logistic regression as the noise grew. With
    ``head="logistic"`` it is the linear probe.

    Args:
        head: ``mlp`` (:class:`~scanhd.baselines.mlp.MLPHeads` defaults) or ``logistic``.
        seed: seed of the MLP; the logistic head is deterministic.
    """

    name = "obs_only"
    modality = "image"

    def __init__(self, head: Literal["mlp", "logistic"] = "mlp", seed: int = 0) -> None:
        self.head = head
        self.seed = seed

    def new_heads(self) -> Heads:
        if self.head == "logistic":
            return logistic_heads()
        return MLPHeads(seed=self.seed)
