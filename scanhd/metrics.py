"""The paper's metrics: Exact, Win@1 and macro-F1 per parameter, and all-five-correct.

All functions take level indices ``(n, P)`` in profile order and return percentages.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from scanhd.arrays import BoolArray, IntArray
from scanhd.profile import SensorProfile


def parameter_metrics(
    profile: SensorProfile, truth: IntArray, predicted: IntArray
) -> dict[str, dict[str, Any]]:
    """Per parameter ``{exact, win1, f1}`` in percent, plus ``average`` and ``all_five``.

    ``win1`` is ``None`` for parameters whose profile entry says Win@1 is not meaningful
    (measurement range); the average Win@1 is over the others. ``all_five`` holds ``exact`` (all
    five levels right) and ``win1`` (every Win@1 parameter within one level and the others exact).
    """
    if truth.shape != predicted.shape:
        raise ValueError(f"truth {truth.shape} and predictions {predicted.shape} differ in shape")
    result: dict[str, dict[str, Any]] = {}
    from sklearn.metrics import f1_score  # imported on use: importing training needs no sklearn

    for k, spec in enumerate(profile.parameters):
        right = truth[:, k] == predicted[:, k]
        near = np.abs(truth[:, k] - predicted[:, k]) <= 1
        f1 = f1_score(
            truth[:, k],
            predicted[:, k],
            labels=list(range(len(spec.levels))),
            average="macro",
            zero_division=0,
        )
        result[spec.name] = {
            "exact": _percent(right),
            "win1": _percent(near) if spec.win1 else None,
            "f1": 100.0 * float(f1),
        }
    names = profile.names
    win1_values = [result[n]["win1"] for n in names if result[n]["win1"] is not None]
    result["average"] = {
        "exact": float(np.mean([result[n]["exact"] for n in names])),
        "win1": float(np.mean(win1_values)) if win1_values else None,
        "f1": float(np.mean([result[n]["f1"] for n in names])),
    }
    tolerant = np.array([spec.win1 for spec in profile.parameters])
    close = np.where(tolerant[None, :], np.abs(truth - predicted) <= 1, truth == predicted)
    result["all_five"] = {
        "exact": _percent((truth == predicted).all(axis=1)),
        "win1": _percent(close.all(axis=1)),
        "f1": None,
    }
    return result


def _percent(mask: BoolArray) -> float:
    return 100.0 * float(mask.mean()) if mask.size else 0.0
