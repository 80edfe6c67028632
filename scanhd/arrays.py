"""The array types passed between modules, named once for the whole project."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float32]
"""Embeddings, hypervectors and scores: float32, which the matrix products take directly."""
Float64Array = NDArray[np.float64]
"""Statistics that need the precision: probabilities, shares, image planes being measured."""
IntArray = NDArray[np.int64]
"""Row indices and class targets."""
BoolArray = NDArray[np.bool_]
"""Masks."""
