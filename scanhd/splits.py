"""Train/test splits that never leak a key across the two sides.

All views of one instruction key share their parameters, so a split that put some views of a
key on each side would test memory of the key, not generalisation. Every split here keeps the
views of a key together.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from scanhd.arrays import IntArray


def key_split(keys: Sequence[str], test_share: float, seed: int) -> tuple[IntArray, IntArray]:
    """Random split by key: about ``test_share`` of the keys go to the test side.

    Returns ``(train_indices, test_indices)``; both sides are non-empty when there are at least
    two keys.
    """
    if not 0 < test_share < 1:
        raise ValueError("test_share must lie strictly between 0 and 1")
    distinct = sorted(set(keys))
    if len(distinct) < 2:
        raise ValueError("a split by key needs at least two distinct keys")
    rng = np.random.default_rng(seed)
    shuffled = rng.permutation(len(distinct))
    n_test = min(max(1, round(test_share * len(distinct))), len(distinct) - 1)
    test_keys = {distinct[i] for i in shuffled[:n_test]}
    test = np.array([i for i, key in enumerate(keys) if key in test_keys], dtype=np.int64)
    train = np.array([i for i, key in enumerate(keys) if key not in test_keys], dtype=np.int64)
    return train, test


def factor_split(
    keys: Sequence[str],
    factor: Sequence[str],
    held_out: str,
    test_share: float,
    seed: int,
) -> tuple[IntArray, IntArray]:
    """Cross-split: unseen keys under an unseen level of one factor.

    Keys are split as in :func:`key_split`; the training side keeps only the views whose
    ``factor`` (position, rotation or lighting) is not ``held_out``, the test side only those
    whose factor is ``held_out``. So a test view differs from everything trained on both in its
    key and in that factor, and no key is on both sides.
    """
    if held_out not in set(factor):
        raise ValueError(f"no sample has the held-out level {held_out!r}")
    train, test = key_split(keys, test_share, seed)
    train = np.array([i for i in train if factor[i] != held_out], dtype=np.int64)
    test = np.array([i for i in test if factor[i] == held_out], dtype=np.int64)
    return train, test


def subsample_keys(keys: Sequence[str], indices: IntArray, fraction: float, seed: int) -> IntArray:
    """The rows of ``indices`` belonging to a random ``fraction`` of their keys (at least one)."""
    if not 0 < fraction <= 1:
        raise ValueError("fraction must lie in (0, 1]")
    distinct = sorted({keys[i] for i in indices})
    rng = np.random.default_rng(seed)
    keep_count = max(1, round(fraction * len(distinct)))
    kept = {distinct[i] for i in rng.permutation(len(distinct))[:keep_count]}
    return np.array([i for i in indices if keys[i] in kept], dtype=np.int64)


def key_folds(keys: Sequence[str], folds: int, seed: int) -> IntArray:
    """Fold number ``0 .. folds - 1`` of every row, by key: ``(n,)``.

    Keys are dealt round-robin in a seeded random order, so fold sizes differ by at most one key
    and all views of a key share a fold. ``folds`` is capped at the number of distinct keys.
    """
    if folds < 2:
        raise ValueError("k-fold needs at least two folds")
    distinct = sorted(set(keys))
    if len(distinct) < 2:
        raise ValueError("k-fold by key needs at least two distinct keys")
    order = np.random.default_rng(seed).permutation(len(distinct))
    fold_of = {distinct[i]: rank % min(folds, len(distinct)) for rank, i in enumerate(order)}
    return np.array([fold_of[key] for key in keys], dtype=np.int64)
