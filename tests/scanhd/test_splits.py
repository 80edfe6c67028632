import numpy as np
import pytest

from scanhd.splits import factor_split, key_folds, key_split, subsample_keys


def test_key_split_keeps_every_key_on_one_side() -> None:
    keys = [f"k{i // 27}" for i in range(27 * 20)]
    train, test = key_split(keys, 0.25, seed=0)
    train_keys = {keys[i] for i in train}
    test_keys = {keys[i] for i in test}
    assert train_keys.isdisjoint(test_keys)
    assert len(test_keys) == 5
    assert sorted([*train, *test]) == list(range(len(keys)))
    again, _ = key_split(keys, 0.25, seed=0)
    other, _ = key_split(keys, 0.25, seed=1)
    assert again.tolist() == train.tolist()
    assert other.tolist() != train.tolist()


def test_key_split_needs_two_keys_and_a_share() -> None:
    with pytest.raises(ValueError, match="two distinct keys"):
        key_split(["a", "a"], 0.5, 0)
    with pytest.raises(ValueError, match="strictly between"):
        key_split(["a", "b"], 1.0, 0)
    train, test = key_split(["a", "b"], 0.01, 0)
    assert len(train) == len(test) == 1


def test_factor_split_holds_out_keys_and_the_factor_level() -> None:
    keys, lighting = [], []
    for key in range(12):
        for view in range(27):
            keys.append(f"k{key}")
            lighting.append(("full", "side", "dark")[view % 3])
    train, test = factor_split(keys, lighting, "dark", 0.25, seed=4)
    assert {lighting[i] for i in test} == {"dark"}
    assert "dark" not in {lighting[i] for i in train}
    assert {keys[i] for i in train}.isdisjoint({keys[i] for i in test})
    assert len(test) == 3 * 9  # three test keys, nine dark views each
    with pytest.raises(ValueError, match="held-out level"):
        factor_split(keys, lighting, "night", 0.25, 0)


def test_subsample_keys_takes_whole_keys() -> None:
    keys = [f"k{i // 3}" for i in range(30)]
    indices = np.arange(30)
    half = subsample_keys(keys, indices, 0.5, seed=0)
    assert len(half) == 15
    kept = {keys[i] for i in half}
    assert all(keys[i] in kept for i in half) and len(kept) == 5
    assert subsample_keys(keys, indices, 1.0, seed=0).tolist() == indices.tolist()


def test_key_folds_keep_keys_together_and_balance_the_folds() -> None:
    keys = [f"k{i // 3}" for i in range(3 * 11)]
    folds = key_folds(keys, 5, seed=2)
    assert folds.shape == (33,)
    for key in set(keys):
        assert len({int(folds[i]) for i, k in enumerate(keys) if k == key}) == 1
    per_fold = np.bincount(folds, minlength=5) // 3
    assert per_fold.max() - per_fold.min() <= 1 and per_fold.sum() == 11
    assert np.array_equal(folds, key_folds(keys, 5, seed=2))
    assert len(set(key_folds(["a", "a", "b"], 5, seed=0).tolist())) == 2
    with pytest.raises(ValueError, match="two distinct keys"):
        key_folds(["a", "a"], 5, seed=0)
