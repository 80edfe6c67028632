"""Confident learning (Northcutt, Jiang and Chuang, 2021) over out-of-sample scores.

Per parameter: cosine scores become probabilities with one softmax temperature fitted by
likelihood on the out-of-sample rows; the threshold of a level is the mean probability that
rows labelled with it give it (its mean self-confidence); a row is a label-issue candidate when
the likeliest level among those at or above their thresholds is not its label (the
off-diagonal of the confident joint). Candidates are ranked by normalised margin, the label's
probability minus the best other level's, most negative first.
"""

from __future__ import annotations

import numpy as np

from scanhd.arrays import Float64Array, FloatArray, IntArray

Probabilities = Float64Array

_TEMPERATURES = np.geomspace(1e-3, 1.0, 61)


def softmax(scores: FloatArray, temperature: float) -> Probabilities:
    """``(n, k)`` scores -> ``(n, k)`` probabilities at ``temperature``."""
    logits = scores.astype(np.float64) / temperature
    logits -= logits.max(axis=1, keepdims=True)
    weights = np.exp(logits)
    probabilities: Probabilities = weights / weights.sum(axis=1, keepdims=True)
    return probabilities


def fit_temperature(blocks: list[FloatArray], targets: IntArray) -> float:
    """The temperature of least negative log-likelihood of ``(n, P)`` labels under P blocks.

    Rows with any label -1 are ignored. Cosine scores of hypervectors span a few hundredths,
    so the grid runs from 0.001 to 1.
    """
    rows = (targets >= 0).all(axis=1)
    if not rows.any():
        return 1.0
    losses = []
    for temperature in _TEMPERATURES:
        loss = 0.0
        for k, block in enumerate(blocks):
            probabilities = softmax(block[rows], float(temperature))
            chosen = probabilities[np.arange(rows.sum()), targets[rows, k]]
            loss -= float(np.log(np.maximum(chosen, 1e-12)).sum())
        losses.append(loss)
    return float(_TEMPERATURES[int(np.argmin(losses))])


def class_thresholds(probabilities: Probabilities, labels: IntArray) -> Float64Array:
    """Mean self-confidence per level ``(k,)``; a level nobody is labelled with gets inf."""
    thresholds = np.full(probabilities.shape[1], np.inf)
    for level in range(probabilities.shape[1]):
        mine = labels == level
        if mine.any():
            thresholds[level] = probabilities[mine, level].mean()
    return thresholds


def confident_levels(probabilities: Probabilities, thresholds: Float64Array) -> IntArray:
    """The likeliest level at or above its threshold per row ``(n,)``, -1 where none is."""
    above = probabilities >= thresholds[None, :]
    masked = np.where(above, probabilities, -1.0)
    return np.where(above.any(axis=1), masked.argmax(axis=1), -1).astype(np.int64)


def normalised_margin(probabilities: Probabilities, labels: IntArray) -> Float64Array:
    """``p(label) - max p(other)`` per row ``(n,)``: negative when another level is likelier."""
    rows = np.arange(len(labels))
    own = probabilities[rows, labels]
    others = probabilities.copy()
    others[rows, labels] = -np.inf
    margin: Float64Array = own - others.max(axis=1)
    return margin
