"""One parameter's memory, read through the hypervector segments that decide it.

The hypervector has three segments (see :mod:`scanhd.hd.encoding`): the instruction alone, the
photo alone and the binding of both. A parameter's *readout* says which of them its memory
compares, as one or more *views*; each view is an :class:`AssociativeMemory` over its own
columns, trained on its own errors, and the parameter's score is the weighted mean of the
views' cosine similarities:

- ``whole``: one view over every dimension, the plain memory;
- ``instruction``: one view over the instruction and the binding, leaving out the photo alone,
  whose changes from view to view can only blur a parameter that the wording decides;
- ``observation``: two views, the instruction alone (weight 1/3) and the photo alone (2/3),
  fused like a late-fusion ensemble. Each modality's memory is sharpened on what that modality
  can tell, so one that knows the surface (a named solder joint, a visible black anodising)
  speaks up even where the other cannot, and the binding is left out.

The recommender reads each parameter by what its profile says drives it; the readouts and the
views' weights were chosen in "The projection encoding, in the order it was made"
(docs/experiments.md).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from itertools import pairwise
from typing import Literal

import numpy as np

from scanhd.arrays import FloatArray, IntArray
from scanhd.errors import NotFittedError
from scanhd.hd.encoding import Segment
from scanhd.hd.memory import AssociativeMemory

Readout = Literal["whole", "instruction", "observation"]
READOUTS: tuple[Readout, ...] = ("whole", "instruction", "observation")

READOUT_VIEWS: Mapping[Readout, tuple[tuple[tuple[Segment, ...], float], ...]] = {
    "whole": ((("instruction", "photo", "binding"), 1.0),),
    "instruction": ((("instruction", "binding"), 1.0),),
    "observation": ((("instruction",), 1.0 / 3.0), (("photo",), 2.0 / 3.0)),
}
"""Per readout, its views: the segments each compares and the view's weight (summing to 1)."""


class ReadoutMemory:
    """Class hypervectors ``prototypes_`` ``(n_classes, D)`` of one parameter, read by views.

    Args:
        memory: an untrained memory whose hyperparameters (classes, epochs, batch size,
            margin, seed) every view takes.
        segments: where each segment lies in the hypervector, as ``(start, end)`` columns.
        readout: one of :data:`READOUTS`.

    A view's class hypervectors occupy its columns of ``prototypes_``; columns no view reads
    stay zero.
    """

    def __init__(
        self,
        memory: AssociativeMemory,
        segments: Mapping[Segment, tuple[int, int]],
        readout: Readout = "whole",
    ) -> None:
        self.memory = memory
        self.segments = segments
        self.readout = readout

    @property
    def n_classes(self) -> int:
        """Number of classes, the template memory's."""
        return self.memory.n_classes

    @property
    def n_views(self) -> int:
        """How many views the readout has: the width of :meth:`partial_fit`'s weights."""
        return len(self._views())

    def fit(self, hypervectors: FloatArray, labels: IntArray) -> ReadoutMemory:
        """Reset, then single pass plus refinement. ``(n, D)``, ``(n,)`` -> self."""
        self._reset(hypervectors.shape[1])
        self.partial_fit(hypervectors, labels)
        self.refine(hypervectors, labels, self.memory.epochs)
        return self

    def partial_fit(self, hypervectors: FloatArray, labels: IntArray) -> FloatArray:
        """Adaptive single pass over new samples; returns the update weights ``(n, n_views)``."""
        if not hasattr(self, "views_"):
            self._reset(hypervectors.shape[1])
        return np.stack(
            [
                memory.partial_fit(_read(hypervectors, columns), labels)
                for memory, columns in zip(self.views_, self.columns_, strict=True)
            ],
            1,
        )

    def refine(self, hypervectors: FloatArray, labels: IntArray, epochs: int) -> int:
        """Refinement epochs of every view; returns their summed last-epoch violations."""
        self._check_fitted()
        return sum(
            memory.refine(_read(hypervectors, columns), labels, epochs)
            for memory, columns in zip(self.views_, self.columns_, strict=True)
        )

    def unlearn(self, hypervectors: FloatArray, labels: IntArray, weights: FloatArray) -> None:
        """Subtract contributions recorded by :meth:`partial_fit` (``weights`` ``(n, n_views)``)."""
        self._check_fitted()
        weights = np.asarray(weights, dtype=np.float32).reshape(len(labels), self.n_views)
        for view, (memory, columns) in enumerate(zip(self.views_, self.columns_, strict=True)):
            memory.unlearn(_read(hypervectors, columns), labels, weights[:, view])

    def scores(self, hypervectors: FloatArray) -> FloatArray:
        """Weighted mean of the views' cosine similarities: ``(n, D)`` -> ``(n, n_classes)``."""
        self._check_fitted()
        total = np.zeros((hypervectors.shape[0], self.n_classes), dtype=np.float32)
        for memory, columns, weight in zip(self.views_, self.columns_, self.weights_, strict=True):
            total += np.float32(weight) * memory.scores(_read(hypervectors, columns))
        return total

    def predict(self, hypervectors: FloatArray) -> IntArray:
        """Highest-scoring class per sample: ``(n, D)`` -> ``(n,)``."""
        predicted: IntArray = self.scores(hypervectors).argmax(axis=1).astype(np.int64)
        return predicted

    def query_matrix(self) -> FloatArray:
        """``Q`` ``(n_classes, D)`` with ``h @ Q.T`` equal to :meth:`scores` for bipolar ``h``.

        A bipolar query has norm ``sqrt(D_v)`` on a view of ``D_v`` columns, so each view's
        cosine is its normalised prototypes over ``sqrt(D_v)``; the views' columns are
        disjoint, so their weighted sum is one matrix.
        """
        self._check_fitted()
        query = np.zeros((self.n_classes, self.dim_), dtype=np.float32)
        for memory, columns, weight in zip(self.views_, self.columns_, self.weights_, strict=True):
            prototypes = memory.prototypes_
            norms = np.maximum(np.linalg.norm(prototypes, axis=1, keepdims=True), 1e-12)
            width = np.float32(np.sqrt(prototypes.shape[1]))
            query[:, columns] = np.float32(weight) * prototypes / (norms * width)
        return query

    @property
    def prototypes_(self) -> FloatArray:
        """Every view's class hypervectors in its own columns: ``(n_classes, D)``."""
        self._check_fitted()
        prototypes = np.zeros((self.n_classes, self.dim_), dtype=np.float32)
        for memory, columns in zip(self.views_, self.columns_, strict=True):
            prototypes[:, columns] = memory.prototypes_
        return prototypes

    def load_prototypes(self, prototypes: FloatArray) -> ReadoutMemory:
        """Restore the array :attr:`prototypes_` returned: ``(n_classes, D)`` -> self."""
        self._reset(prototypes.shape[1])
        if prototypes.shape[0] != self.n_classes:
            raise ValueError(
                f"expected {self.n_classes} class hypervectors, got {prototypes.shape}"
            )
        for memory, columns in zip(self.views_, self.columns_, strict=True):
            memory.prototypes_ = np.ascontiguousarray(prototypes[:, columns], dtype=np.float32)
        return self

    def _views(self) -> tuple[tuple[tuple[Segment, ...], float], ...]:
        if self.readout not in READOUT_VIEWS:
            raise ValueError(f"readout must be one of {READOUTS}, not {self.readout!r}")
        return READOUT_VIEWS[self.readout]

    def _reset(self, dim: int) -> None:
        views = self._views()
        self.dim_ = dim
        self.columns_ = [self._columns(names, dim) for names, _ in views]
        self.weights_ = [weight for _, weight in views]
        self.views_ = []
        for names, columns in zip((names for names, _ in views), self.columns_, strict=True):
            width = _width(columns, dim)
            if width == 0:
                # Only a zero unimodal share leaves a segment empty; a view over nothing would
                # score every class 0 and silently drop its share of the evidence.
                raise ValueError(
                    f"the {self.readout} readout reads {names}, which has no dimensions"
                )
            self.views_.append(self.memory.untrained(width))

    def _columns(self, names: Sequence[Segment], dim: int) -> slice | IntArray:
        """The columns of ``names``: a slice where they are contiguous (no copy on indexing)."""
        ranges = sorted(self.segments[name] for name in names)
        if any(end > dim for _, end in ranges):
            raise ValueError(f"segments {dict(self.segments)} do not fit in {dim} dimensions")
        contiguous = all(left[1] == right[0] for left, right in pairwise(ranges))
        if contiguous:
            return slice(ranges[0][0], ranges[-1][1])
        return np.concatenate([np.arange(start, end) for start, end in ranges])

    def _check_fitted(self) -> None:
        if not hasattr(self, "views_"):
            raise NotFittedError("the memory is not trained; call fit() first")


def _read(hypervectors: FloatArray, columns: slice | IntArray) -> FloatArray:
    """A view's columns of ``(n, D)`` hypervectors, row-major: taking scattered columns yields
    a column-major copy, whose rows the memory would gather batch after batch from all over."""
    return np.ascontiguousarray(hypervectors[:, columns])


def _width(columns: slice | IntArray, dim: int) -> int:
    if isinstance(columns, slice):
        return len(range(*columns.indices(dim)))
    return len(columns)
