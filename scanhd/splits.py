"""Train/test splits that never leak a key across the two sides.

All views of one instruction key share their parameters, so a split that put some views of a
key on each side would test memory of the key, not generalisation. Every split here keeps the
views of a key together.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

IntArray = NDArray[np.int64]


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
