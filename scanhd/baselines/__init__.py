"""Baselines evaluated side by side with ScanHD on the same embeddings and splits.

``BASELINES`` maps each report key to a factory taking ``seed``; deterministic methods
(``rule_lookup``, ``text_lr``, ``text_knn``) accept and ignore it so that every method is built
the same way.
"""

from __future__ import annotations

from collections.abc import Callable

from scanhd.baselines.base import Features, Method
from scanhd.baselines.fusion import EarlyFusion, LateFusion
from scanhd.baselines.hdc_peer import TorchHDPeer
from scanhd.baselines.lookup import RuleLookup
from scanhd.baselines.unimodal import ObservationOnly, TextLogisticRegression, TextNearestNeighbours

BASELINES: dict[str, Callable[..., Method]] = {
    "rule_lookup": lambda seed: RuleLookup(),
    "text_lr": lambda seed: TextLogisticRegression(),
    "text_knn": lambda seed: TextNearestNeighbours(),
    "obs_only": lambda seed: ObservationOnly(seed=seed),
    "early_fusion": lambda seed: EarlyFusion(seed=seed),
    "late_fusion": lambda seed: LateFusion(seed=seed),
    "torchhd": lambda seed: TorchHDPeer(seed=seed),
}


def build_baseline(name: str, seed: int) -> Method:
    """The baseline reported as ``name``, with its default hyperparameters and ``seed``."""
    try:
        factory = BASELINES[name]
    except KeyError:
        raise ValueError(f"unknown baseline '{name}'; known: {sorted(BASELINES)}") from None
    return factory(seed)


__all__ = ["BASELINES", "Features", "Method", "build_baseline"]
