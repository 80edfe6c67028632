"""Joint decoding of the parameters over the configurations that training has shown.

The memories score each parameter on its own, but the parameters of one scan are not
independent: the surface that sets the exposure also sets the light intensity and the dynamic
range, and the requested detail sets both the sampling frequency and, on a neutral surface, the
exposure. Decoding every parameter by its own argmax throws that coupling away and produces
configurations no expert ever chose (a low light intensity with the long exposure of a dark
surface).

:class:`ConfigurationSet` remembers which full configurations the training labels contained,
with how many samples each, and decodes a query to the configuration of the largest summed
similarity, ``argmax_c sum_p cos(h, C_p[c_p]) - penalty * [c unknown]``: the similarity of ``h``
to the bundle of that configuration's class hypervectors, less a penalty for a configuration
training has not shown. A penalty of 0 is each parameter's own argmax. Learned configurations
grow with every correction and shrink when a sample is unlearned.
"""

from __future__ import annotations

import numpy as np

from scanhd.arrays import FloatArray, IntArray
from scanhd.errors import NotFittedError

DEFAULT_UNKNOWN_PENALTY = 0.03
"""The largest penalty at which corrections learned incrementally still raise the small world's
held-out Exact (a larger one lifts all-five Exact on validation keys but lowers it); chosen in
"The projection encoding, in the order it was made" (docs/experiments.md)."""


class ConfigurationSet:
    """The configurations ``configurations_`` ``(m, P)`` seen in training, ``counts_`` ``(m,)``.

    Args:
        n_parameters: ``P``, the number of parameters of a configuration.
        unknown_penalty: what a configuration never seen in training pays, in summed cosine
            similarity; 0 decodes each parameter on its own, infinity only known
            configurations. A finite penalty lets strong evidence through to a configuration
            that training has not shown yet, which matters while the store is small.
    """

    def __init__(self, n_parameters: int, unknown_penalty: float = DEFAULT_UNKNOWN_PENALTY) -> None:
        self.n_parameters = n_parameters
        self.unknown_penalty = unknown_penalty

    def fit(self, targets: IntArray) -> ConfigurationSet:
        """Reset, then count the rows of ``targets`` ``(n, P)``."""
        self._reset()
        self.partial_fit(targets)
        return self

    def partial_fit(self, targets: IntArray) -> ConfigurationSet:
        """Count more configurations ``(n, P)``, keeping those counted before."""
        targets = self._check(targets)
        if not hasattr(self, "configurations_"):
            self._reset()
        merged = np.concatenate([self.configurations_, targets])
        weights = np.concatenate([self.counts_, np.ones(len(targets), dtype=np.int64)])
        self._set(merged, weights)
        return self

    def unlearn(self, targets: IntArray) -> None:
        """Uncount configurations ``(n, P)``; one seen no more is forgotten."""
        self._check_fitted()
        targets = self._check(targets)
        merged = np.concatenate([self.configurations_, targets])
        weights = np.concatenate([self.counts_, -np.ones(len(targets), dtype=np.int64)])
        self._set(merged, weights)

    def decode(self, scores: list[FloatArray]) -> tuple[IntArray, FloatArray]:
        """Best configuration per query, with a margin per parameter.

        P x ``(n, k_p)`` similarities -> ``(n, P)`` levels, ``(n, P)`` margins. A
        configuration scores its levels' summed similarity, less ``unknown_penalty`` when
        training has not shown it. The best unknown configuration is each parameter's own
        argmax, so only that one competes with the known ones. A parameter's margin is how much
        the score loses when that parameter takes another level. With nothing learned yet,
        every configuration is unknown alike and each parameter is decoded on its own.
        """
        self._check_fitted()
        if len(scores) != self.n_parameters:
            raise ValueError(f"expected {self.n_parameters} score blocks, got {len(scores)}")
        widths = [block.shape[1] for block in scores]
        rows = np.arange(scores[0].shape[0])
        own = predictions_of(scores)
        own_total = sum(block[rows, own[:, k]] for k, block in enumerate(scores))
        known = self._codes(self.configurations_, widths)
        penalty = self.unknown_penalty if len(known) else 0.0
        own_score = own_total - self._penalty(own, known, widths, penalty)
        totals = np.zeros((len(rows), len(known)), dtype=np.float32)
        for k, block in enumerate(scores):
            totals += block[:, self.configurations_[:, k]]
        if len(known):
            best = totals.argmax(axis=1)
            best_known = totals[rows, best]
            take_known = best_known >= own_score
            chosen = np.where(take_known[:, None], self.configurations_[best], own)
            chosen_score = np.where(take_known, best_known, own_score)
        else:
            chosen, chosen_score = own, own_score
        margins = np.zeros(chosen.shape, dtype=np.float32)
        for k, block in enumerate(scores):
            # The best rival with another level of parameter k: a known one, or the others'
            # argmax with k's best other level, penalised if unknown.
            others = block.copy()
            others[rows, chosen[:, k]] = -np.inf
            rival_config = own.copy()
            rival_config[:, k] = others.argmax(axis=1)
            rival = (
                own_total
                - block[rows, own[:, k]]
                + others.max(axis=1)
                - self._penalty(rival_config, known, widths, penalty)
            )
            if len(known):
                differs = self.configurations_[None, :, k] != chosen[:, k][:, None]
                rival = np.maximum(rival, np.where(differs, totals, -np.inf).max(axis=1))
            margins[:, k] = chosen_score - rival
        return chosen, margins

    def _penalty(
        self, configurations: IntArray, known: IntArray, widths: list[int], penalty: float
    ) -> FloatArray:
        unknown = ~np.isin(self._codes(configurations, widths), known)
        return np.where(unknown, np.float32(penalty), np.float32(0))

    @staticmethod
    def _codes(configurations: IntArray, widths: list[int]) -> IntArray:
        """One integer per configuration (mixed radix over the level counts)."""
        if not len(configurations):
            return np.zeros(0, dtype=np.int64)
        codes: IntArray = np.ravel_multi_index(tuple(configurations.T), tuple(widths))
        return codes.astype(np.int64)

    def state(self) -> dict[str, np.ndarray]:
        """Learned arrays, for saving."""
        self._check_fitted()
        return {"levels": self.configurations_, "counts": self.counts_}

    def load_state(self, arrays: dict[str, np.ndarray]) -> ConfigurationSet:
        """Restore the arrays returned by :meth:`state`."""
        configurations = arrays["levels"].astype(np.int64).reshape(-1, self.n_parameters)
        counts = arrays["counts"].astype(np.int64)
        if counts.shape != (len(configurations),) or (counts <= 0).any():
            raise ValueError("configuration counts must be positive, one per configuration")
        self.configurations_, self.counts_ = configurations, counts
        return self

    def _set(self, configurations: IntArray, weights: IntArray) -> None:
        unique, inverse = np.unique(configurations, axis=0, return_inverse=True)
        counts = np.bincount(inverse.reshape(-1), weights=weights, minlength=len(unique))
        if (counts < 0).any():
            raise ValueError("cannot unlearn a configuration that was never learned")
        keep = counts > 0
        self.configurations_ = unique[keep].astype(np.int64).reshape(-1, self.n_parameters)
        self.counts_ = counts[keep].astype(np.int64)

    def _reset(self) -> None:
        self.configurations_ = np.zeros((0, self.n_parameters), dtype=np.int64)
        self.counts_ = np.zeros(0, dtype=np.int64)

    def _check(self, targets: IntArray) -> IntArray:
        targets = np.asarray(targets, dtype=np.int64)
        if targets.ndim != 2 or targets.shape[1] != self.n_parameters:
            raise ValueError(
                f"configurations must have shape (n, {self.n_parameters}), got {targets.shape}"
            )
        if targets.size and targets.min() < 0:
            raise ValueError("configuration levels must be 0 or more")
        return targets

    def _check_fitted(self) -> None:
        if not hasattr(self, "configurations_"):
            raise NotFittedError("the configuration set is not trained; call fit() first")


def predictions_of(scores: list[FloatArray]) -> IntArray:
    """Argmax level per parameter: P x ``(n, k_p)`` -> ``(n, P)``."""
    return np.stack([block.argmax(axis=1) for block in scores], axis=1).astype(np.int64)
