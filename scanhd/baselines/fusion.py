"""Multimodal fusion baselines: feature-level (early) and decision-level (late)."""

from __future__ import annotations

from typing import Literal

from scanhd.arrays import IntArray
from scanhd.baselines.base import Features, Heads, check_fitted
from scanhd.baselines.embedding import EmbeddingClassifier
from scanhd.baselines.mlp import MLPHeads
from scanhd.baselines.unimodal import ObservationOnly, TextLogisticRegression
from scanhd.hd.configurations import predictions_of


class EarlyFusion(EmbeddingClassifier):
    """An MLP on the concatenated standardised photo and instruction embeddings.

    Args:
        hidden: width of the single hidden layer.
        max_epochs: cap on epochs; early stopping usually ends training well before it.
        seed: seed of the weights, the internal validation split and the batch order.
    """

    name = "early_fusion"
    modality = "both"

    def __init__(self, hidden: int = 256, max_epochs: int = 200, seed: int = 0) -> None:
        self.hidden = hidden
        self.max_epochs = max_epochs
        self.seed = seed

    def new_heads(self) -> Heads:
        return MLPHeads(hidden=self.hidden, max_epochs=self.max_epochs, seed=self.seed)


class LateFusion:
    """Instruction-only and observation-only classifiers whose probabilities are averaged.

    Each parameter's level is the argmax of the mean of the two modalities' class probabilities.
    Neither side sees the other modality, so a parameter that only the combination of both
    determines is out of its reach; that is what separates it from early fusion.

    Args:
        image_head: the observation side's model, as in :class:`ObservationOnly`.
        seed: seed of the observation side.
    """

    name = "late_fusion"

    def __init__(self, image_head: Literal["mlp", "logistic"] = "mlp", seed: int = 0) -> None:
        self.image_head = image_head
        self.seed = seed

    def fit(self, features: Features, targets: IntArray) -> LateFusion:
        """Reset and train both sides on ``n`` pairs with level indices ``(n, P)``."""
        self.text_model_ = TextLogisticRegression().fit(features, targets)
        self.image_model_ = ObservationOnly(self.image_head, self.seed).fit(features, targets)
        return self

    def predict(self, features: Features) -> IntArray:
        """Level indices ``(n, P)``."""
        check_fitted(self, "image_model_", self.name)
        text_blocks = self.text_model_.scores(features)
        image_blocks = self.image_model_.scores(features)
        # Both sides derive their column counts from the same targets, so the blocks align; the
        # argmax of the mean is that of the sum.
        return predictions_of([t + i for t, i in zip(text_blocks, image_blocks, strict=True)])
