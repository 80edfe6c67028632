"""Which object a photo shows, from its image embedding and the labelled photos of a reference.

Linear discriminant analysis: the nearest class mean after whitening by the pooled
within-class covariance (shrunk towards a diagonal, Ledoit-Wolf), with class probabilities.
On the default world's photometric descriptor, 5-fold by key with the views of a key pooled,
it names the object of about 89% of keys, against 80-88% for a cosine kNN; and the shrinkage
keeps its mistakes soft: the true object gets under 10% of the belief on about 2% of keys,
against 3% without it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from flywheel.checks.confident import Probabilities
from scanhd.arrays import FloatArray, IntArray

if TYPE_CHECKING:
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis


class ObjectRecogniser:
    """Object probabilities ``(m, len(labels))`` of photos, over the labels of a reference."""

    def __init__(self, labels: Sequence[str]) -> None:
        self.labels: tuple[str, ...] = tuple(sorted(set(labels)))
        """Every object label the recogniser may answer, in column order."""
        self._model: LinearDiscriminantAnalysis | None = None
        self._columns: IntArray = np.zeros(0, dtype=np.int64)

    def fit(self, images: FloatArray, labels: Sequence[str]) -> ObjectRecogniser:
        """Learn from ``(n, d_o)`` embeddings and their ``n`` labels (a subset of ``labels``)."""
        present = sorted(set(labels))
        unknown = set(present) - set(self.labels)
        if unknown:
            raise ValueError(f"labels outside the recogniser's: {sorted(unknown)}")
        self._columns = np.array([self.labels.index(label) for label in present], dtype=np.int64)
        # One class leaves nothing to discriminate; every photo is that object.
        self._model = None
        if len(present) > 1:
            # Imported on fitting only (a stored one imports it as it loads): commands that
            # check nothing start without scikit-learn.
            from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

            self._model = LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto").fit(
                images, list(labels)
            )
        return self

    def probabilities(self, images: FloatArray) -> Probabilities:
        """``(m, d_o)`` -> ``(m, len(labels))``; labels absent from the fit get 0."""
        out = np.zeros((len(images), len(self.labels)), dtype=np.float64)
        if self._model is None:
            out[:, self._columns] = 1.0
            return out
        order = [self.labels.index(str(label)) for label in self._model.classes_]
        out[:, order] = self._model.predict_proba(images)
        return out


def out_of_fold_probabilities(
    images: FloatArray, labels: Sequence[str | None], folds: IntArray
) -> tuple[tuple[str, ...], Probabilities]:
    """Label columns and ``(n, L)`` probabilities, each row from a fit without its fold.

    So a photo is never recognised by the other views of its own key, which would only echo
    the manifest's label. Rows without a label are recognised but never learned from.
    """
    recogniser = ObjectRecogniser([label for label in labels if label is not None])
    labelled = np.array([label is not None for label in labels])
    out = np.zeros((len(images), len(recogniser.labels)), dtype=np.float64)
    for fold in np.unique(folds):
        train, test = (folds != fold) & labelled, folds == fold
        chosen = [str(labels[int(row)]) for row in np.flatnonzero(train)]
        out[test] = recogniser.fit(images[train], chosen).probabilities(images[test])
    return recogniser.labels, out
