"""Gradient-boosted trees on the photo embedding beside the instruction embedding's leading
principal components."""

from __future__ import annotations

from functools import partial

import numpy as np
from sklearn.decomposition import PCA
from sklearn.ensemble import HistGradientBoostingClassifier

from scanhd.arrays import FloatArray, IntArray
from scanhd.baselines.base import Features, check_fitted, check_targets
from scanhd.baselines.sklearn_heads import SklearnHeads
from scanhd.hd.configurations import predictions_of


class GradientBoostedFusion:
    """One ``HistGradientBoostingClassifier`` per parameter on ``[photo, PCA(instruction)]``.

    The instruction side is reduced to its ``text_components`` leading principal components
    (fitted on the training rows): trees over the lite encoder's 2,432 text dimensions took
    about 570 s per fit on this project's machine, against about 17 s with 16 components, and
    a tree splits on one coordinate at a time, which a hashed lexical coordinate or a sentence
    embedding's coordinate carries little of alone. Boosting stops early on an internal
    validation share of the rows.

    Args:
        text_components: principal components kept of the instruction embedding.
        learning_rate: shrinkage of each tree.
        max_iter: cap on boosting iterations per parameter.
        seed: seed of the PCA solver and of the internal validation split.
    """

    name = "hgb_fusion"

    def __init__(
        self,
        text_components: int = 16,
        learning_rate: float = 0.1,
        max_iter: int = 200,
        seed: int = 0,
    ) -> None:
        self.text_components = text_components
        self.learning_rate = learning_rate
        self.max_iter = max_iter
        self.seed = seed

    def fit(self, features: Features, targets: IntArray) -> GradientBoostedFusion:
        """Reset and train on ``n`` pairs with level indices ``(n, P)``."""
        targets = check_targets(targets, len(features))
        components = min(self.text_components, *features.texts.shape)
        self.projection_ = PCA(components, random_state=self.seed).fit(features.texts)
        make = partial(
            HistGradientBoostingClassifier,
            learning_rate=self.learning_rate,
            max_iter=self.max_iter,
            early_stopping=True,
            random_state=self.seed,
        )
        self.heads_ = SklearnHeads(make).fit(self._inputs(features), targets)
        return self

    def scores(self, features: Features) -> list[FloatArray]:
        """Per parameter, ``(n, k_p)`` class probabilities."""
        check_fitted(self, "heads_", self.name)
        return self.heads_.scores(self._inputs(features))

    def predict(self, features: Features) -> IntArray:
        """Level indices ``(n, P)``."""
        return predictions_of(self.scores(features))

    def _inputs(self, features: Features) -> FloatArray:
        texts = self.projection_.transform(features.texts)
        inputs: FloatArray = np.hstack([features.images, texts]).astype(np.float32)
        return inputs
