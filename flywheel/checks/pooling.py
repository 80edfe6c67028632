"""Averaging per-view values over the views that belong together (one key, one label)."""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import numpy as np

from scanhd.arrays import Float64Array


def group_mean(values: Float64Array, groups: Sequence[Hashable]) -> Float64Array:
    """Each row replaced by the mean of the rows of its group: ``(n, ...)`` -> ``(n, ...)``.

    The views of one key show one instance under one label, so their evidence is pooled before
    any decision; a lighting that misleads one view is outvoted by the others.
    """
    index: dict[Hashable, int] = {}
    codes = np.array([index.setdefault(group, len(index)) for group in groups], dtype=np.int64)
    flat = values.reshape(len(values), -1)
    sums = np.zeros((len(index), flat.shape[1]), dtype=np.float64)
    np.add.at(sums, codes, flat)
    counts = np.bincount(codes, minlength=len(index)).astype(np.float64)
    return (sums / counts[:, None])[codes].reshape(values.shape)
