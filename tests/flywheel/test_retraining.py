"""The promotion gate: how far a candidate's held-out average Exact may fall below its parent's."""

from __future__ import annotations

import numpy as np
import pytest

from flywheel.retraining import RetrainPolicy, allowed_drop

POLICY = RetrainPolicy(tolerance_points=0.5)


def shares(right: list[int], samples: int, parameters: int = 5) -> np.ndarray:
    """Per sample, the percentage right when ``right[i]`` of its parameters are."""
    return 100.0 * np.resize(np.asarray(right, dtype=np.float64), samples) / parameters


def test_identical_answers_allow_the_tolerance_alone() -> None:
    parent = shares([5, 4, 3, 5], 54)
    assert allowed_drop(parent, parent.copy(), POLICY) == pytest.approx(0.5)


def test_two_answers_of_a_small_held_out_set_are_noise() -> None:
    parent = shares([5, 4, 3], 54)
    candidate = parent.copy()
    candidate[[7, 30]] -= 20.0  # two parameters of two samples turn wrong: 0.74 points
    drop = parent.mean() - candidate.mean()
    assert drop > POLICY.tolerance_points
    assert allowed_drop(parent, candidate, POLICY) > drop
    # Without the noise allowance the same comparison would hold the candidate back.
    strict = RetrainPolicy(tolerance_points=0.5, noise_z=0.0)
    assert allowed_drop(parent, candidate, strict) == pytest.approx(0.5)


def test_a_drop_across_the_held_out_set_is_not_noise() -> None:
    parent = shares([5, 4, 3], 540)
    candidate = parent.copy()
    candidate[::5] -= 20.0  # one sample in five loses a parameter: 4 points
    drop = parent.mean() - candidate.mean()
    assert drop == pytest.approx(4.0)
    assert allowed_drop(parent, candidate, POLICY) < drop


def test_the_allowance_shrinks_as_the_held_out_set_grows() -> None:
    small, large = shares([5, 4], 50), shares([5, 4], 5000)
    worse_small, worse_large = small.copy(), large.copy()
    worse_small[::10] -= 20.0
    worse_large[::10] -= 20.0
    assert allowed_drop(large, worse_large, POLICY) < allowed_drop(small, worse_small, POLICY)
    assert allowed_drop(large, worse_large, POLICY) == pytest.approx(0.5, abs=0.3)


def test_one_sample_has_no_measured_noise() -> None:
    assert allowed_drop(np.array([100.0]), np.array([80.0]), POLICY) == pytest.approx(0.5)


def test_views_of_one_key_count_as_one_observation() -> None:
    # Two keys of 27 views: one key loses a parameter on every view. Counted per view that
    # looks like 54 agreeing observations; by key it is one of two, which tells little.
    parent = shares([5], 54)
    candidate = parent.copy()
    candidate[:27] -= 20.0
    keys = ["k1"] * 27 + ["k2"] * 27
    drop = parent.mean() - candidate.mean()
    assert allowed_drop(parent, candidate, POLICY) < drop
    assert allowed_drop(parent, candidate, POLICY, keys) > drop
    # The same drop spread over many keys is measured as precisely as before.
    many = [f"k{i}" for i in range(54)]
    assert allowed_drop(parent, candidate, POLICY, many) == pytest.approx(
        allowed_drop(parent, candidate, POLICY)
    )
