"""Baselines evaluated side by side with ScanHD on the same embeddings and splits.

``BASELINES`` maps each report key to a factory taking ``seed`` and hyperparameters;
deterministic methods (``rule_lookup``, ``text_lr``, ``text_knn``) accept and ignore the seed so
that every method is built the same way. ``SEARCH`` lists, per baseline, the values of its
hyperparameters that an evaluation tries on validation keys before it fits the baseline with
the best of them (:mod:`scanhd.evaluation.protocol`).
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import product
from typing import Any

from scanhd.baselines.base import Features, Method
from scanhd.baselines.boosting import GradientBoostedFusion
from scanhd.baselines.fusion import EarlyFusion, LateFusion
from scanhd.baselines.hdc_peer import TorchHDPeer
from scanhd.baselines.lookup import RuleLookup
from scanhd.baselines.unimodal import ObservationOnly, TextLogisticRegression, TextNearestNeighbours

BASELINES: dict[str, Callable[..., Method]] = {
    "rule_lookup": lambda seed: RuleLookup(),
    "text_lr": lambda seed, **chosen: TextLogisticRegression(**chosen),
    "text_knn": lambda seed, **chosen: TextNearestNeighbours(**chosen),
    "obs_only": lambda seed, **chosen: ObservationOnly(seed=seed, **chosen),
    "early_fusion": lambda seed, **chosen: EarlyFusion(seed=seed, **chosen),
    "late_fusion": lambda seed, **chosen: LateFusion(seed=seed, **chosen),
    "torchhd": lambda seed, **chosen: TorchHDPeer(seed=seed, **chosen),
    "hgb_fusion": lambda seed, **chosen: GradientBoostedFusion(seed=seed, **chosen),
}

SEARCH: dict[str, dict[str, tuple[Any, ...]]] = {
    "text_lr": {"c": (0.1, 1.0, 10.0)},
    "text_knn": {"k": (1, 54, 135)},
    "obs_only": {"head": ("mlp", "logistic")},
    "early_fusion": {"hidden": (128, 512)},
    "late_fusion": {"image_head": ("mlp", "logistic")},
    "torchhd": {"dim": (2_000, 10_000)},
    "hgb_fusion": {"text_components": (16, 48)},
}
"""Values tried per hyperparameter: the strength of a regression, the neighbours of a vote
(the 27 views of a key share one instruction, so ``k`` counts about 1, 2 and 5 instructions),
the width or kind of a network, the dimension of the peer's hypervectors (its refinement
epochs, 5 or 20, scored alike on validation keys: it stops erring within five), the text
detail trees see. The lookup table has none."""


def candidates(name: str) -> list[dict[str, Any]]:
    """Every combination of ``name``'s searched values (one empty one if it has none)."""
    grid = SEARCH.get(name, {})
    return [dict(zip(grid, values, strict=True)) for values in product(*grid.values())]


def build_baseline(name: str, seed: int, **hyperparameters: Any) -> Method:
    """The baseline reported as ``name`` with ``seed`` and the given hyperparameters (the
    others at their defaults)."""
    try:
        factory = BASELINES[name]
    except KeyError:
        raise ValueError(f"unknown baseline '{name}'; known: {sorted(BASELINES)}") from None
    return factory(seed, **hyperparameters)


__all__ = ["BASELINES", "SEARCH", "Features", "Method", "build_baseline", "candidates"]
