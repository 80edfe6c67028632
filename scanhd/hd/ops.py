"""Pure hypervector operations on numpy arrays.

The bottom layer of the hyperdimensional stack: no state, no learning. Bipolar hypervectors are
float32 arrays of -1 and +1 so that they feed BLAS matrix products directly.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from scanhd.arrays import FloatArray


def random_bipolar(rows: int, cols: int, rng: np.random.Generator) -> NDArray[np.int8]:
    """A ``(rows, cols)`` matrix of independent, equiprobable -1/+1 entries (int8 to store)."""
    return (rng.integers(0, 2, size=(rows, cols), dtype=np.int8) * 2 - 1).astype(np.int8)


def row_norms(values: FloatArray) -> FloatArray:
    """Euclidean norm of each row: ``(n, D)`` -> ``(n,)``."""
    norms: FloatArray = np.sqrt(np.einsum("ij,ij->i", values, values))
    return norms


def sign(values: FloatArray) -> FloatArray:
    """Element-wise sign onto {-1, +1}; exact zeros go to +1 so the result stays bipolar."""
    return np.where(values >= 0, np.float32(1), np.float32(-1)).astype(np.float32, copy=False)


def bind(first: FloatArray, second: FloatArray) -> FloatArray:
    """Hadamard binding ``a * b``: quasi-orthogonal to both inputs, similarity-preserving."""
    return first * second


def bundle(*hypervectors: FloatArray) -> FloatArray:
    """Bundling by component-wise summation (not re-signed)."""
    total = np.zeros_like(hypervectors[0])
    for hypervector in hypervectors:
        total += hypervector
    return total


def cosine_similarity(
    queries: FloatArray, prototypes: FloatArray, query_norms: FloatArray | None = None
) -> FloatArray:
    """Cosine similarity of every query to every prototype.

    ``queries`` ``(n, D)``, ``prototypes`` ``(k, D)`` -> ``(n, k)``. A zero prototype (a class not
    seen yet) has similarity 0 to everything. ``query_norms`` ``(n, 1)``, when the caller has
    them (the same queries met again every epoch), saves computing them.
    """
    if query_norms is None:
        query_norms = row_norms(queries)[:, None]
    prototype_norms = row_norms(prototypes)
    dots = queries @ prototypes.T
    denominator = np.maximum(query_norms * prototype_norms[None, :], np.float32(1e-12))
    similarity: FloatArray = (dots / denominator).astype(np.float32, copy=False)
    return similarity
