"""Classifiers over one embedding matrix: pick the modality, standardise, score each parameter.

Every learned baseline but the lookup rule is one of these; they differ only in the modality they
read, whether the inputs are standardised, and the per-parameter heads on top.
"""

from __future__ import annotations

from typing import ClassVar

from sklearn.preprocessing import StandardScaler

from scanhd.arrays import FloatArray, IntArray
from scanhd.baselines.base import Features, Heads, Modality, check_fitted, check_targets
from scanhd.hd.configurations import predictions_of


class EmbeddingClassifier:
    """Base of the embedding classifiers; subclasses set the class attributes and ``new_heads``.

    The standardisation (per-feature zero mean, unit variance, learned on the training split) is
    the one every standardised baseline shares, so that differences between methods come from
    the model and not from the preprocessing.
    """

    name: str
    modality: ClassVar[Modality]
    standardise: ClassVar[bool] = True

    def new_heads(self) -> Heads:
        """Fresh, unfitted heads built from this method's hyperparameters."""
        raise NotImplementedError

    def fit(self, features: Features, targets: IntArray) -> EmbeddingClassifier:
        """Reset and train on ``n`` pairs with level indices ``(n, P)``."""
        targets = check_targets(targets, len(features))
        inputs = features.matrix(self.modality)
        self.scaler_ = StandardScaler().fit(inputs) if self.standardise else None
        self.heads_ = self.new_heads().fit(self._prepare(inputs), targets)
        return self

    def scores(self, features: Features) -> list[FloatArray]:
        """Per parameter, ``(n, k_p)`` level scores (probabilities for probabilistic heads)."""
        check_fitted(self, "heads_", self.name)
        return self.heads_.scores(self._prepare(features.matrix(self.modality)))

    def predict(self, features: Features) -> IntArray:
        """Level indices ``(n, P)``."""
        return predictions_of(self.scores(features))

    def _prepare(self, inputs: FloatArray) -> FloatArray:
        if self.scaler_ is None:
            return inputs
        return self.scaler_.transform(inputs).astype(inputs.dtype, copy=False)  # type: ignore[no-any-return]
