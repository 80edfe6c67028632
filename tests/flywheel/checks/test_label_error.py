"""Confident learning over out-of-sample probabilities, and the label-error check built on it."""

from __future__ import annotations

import numpy as np

from flywheel.checks.confident import (
    class_thresholds,
    confident_levels,
    fit_temperature,
    normalised_margin,
)
from flywheel.checks.label_error import CONFIDENT, POSSIBLE, check_label_errors
from scanhd.profile import SensorProfile


def test_thresholds_are_the_mean_self_confidence_of_each_level() -> None:
    probabilities = np.array([[0.8, 0.2, 0.0], [0.6, 0.4, 0.0], [0.3, 0.7, 0.0]])
    thresholds = class_thresholds(probabilities, np.array([0, 0, 1]))
    np.testing.assert_allclose(thresholds[:2], [0.7, 0.7])
    assert thresholds[2] == np.inf


def test_the_confident_level_is_the_likeliest_at_or_above_its_threshold() -> None:
    probabilities = np.array([[0.5, 0.45, 0.05], [0.2, 0.3, 0.5]])
    thresholds = np.array([0.6, 0.4, 0.9])
    np.testing.assert_array_equal(confident_levels(probabilities, thresholds), [1, -1])


def test_normalised_margin_is_negative_when_another_level_is_likelier() -> None:
    probabilities = np.array([[0.7, 0.2, 0.1], [0.1, 0.6, 0.3]])
    np.testing.assert_allclose(normalised_margin(probabilities, np.array([0, 0])), [0.5, -0.5])


def test_the_fitted_temperature_recovers_the_scale_of_the_scores() -> None:
    rng = np.random.default_rng(0)
    logits = 2.0 * rng.normal(size=(20000, 3))
    # argmax(logits + Gumbel noise) draws a label from softmax(logits).
    labels = np.argmax(logits + rng.gumbel(size=logits.shape), axis=1)[:, None]
    scores = (0.05 * logits).astype(np.float32)
    assert 0.045 < fit_temperature([scores], labels) < 0.056


def _probabilities(rows: list[list[float]]) -> list[np.ndarray]:
    """The same level probabilities for each of the five parameters."""
    block = np.array(rows, dtype=np.float64)
    return [block] * 5


def test_confident_disagreement_fails_and_is_ranked_first(profile: SensorProfile) -> None:
    probabilities = _probabilities(
        [[0.02, 0.03, 0.95], [0.5, 0.3, 0.2], [0.3, 0.6, 0.1], [0.9, 0.05, 0.05]]
    )
    labels = np.zeros((4, 5), dtype=np.int64)
    thresholds = [np.array([0.6, 0.5, 0.9])] * 5
    results = check_label_errors(
        profile, probabilities, labels, thresholds, ["a", "b", "c", "d"], 0.9
    )
    first, second, third, fourth = results
    assert not first.passed and first.cause == CONFIDENT
    assert (
        "sampling_frequency is labelled 100 but memories trained without this key" in first.reason
    )
    assert "give 1000 (95%; the label 2%)" in first.reason
    assert "label-issue rank 1 of 2" in first.reason
    assert second.passed and second.cause == "passed"
    assert third.passed and third.cause == POSSIBLE and "rank 2 of 2" in third.reason
    assert fourth.passed and fourth.score is not None and fourth.score > 0


def test_rows_of_one_group_share_a_rank_and_invalid_labels_are_skipped(
    profile: SensorProfile,
) -> None:
    probabilities = _probabilities([[0.02, 0.03, 0.95]] * 3)
    labels = np.zeros((3, 5), dtype=np.int64)
    labels[2, 1] = -1
    thresholds = [np.array([0.6, 0.5, 0.9])] * 5
    results = check_label_errors(profile, probabilities, labels, thresholds, ["k", "k", "j"], 0.9)
    assert "rank 1 of 1" in results[0].reason and "rank 1 of 1" in results[1].reason
    assert results[2].skipped and "see physical" in results[2].reason
