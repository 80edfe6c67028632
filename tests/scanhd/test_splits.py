import pytest

from scanhd.splits import key_split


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
