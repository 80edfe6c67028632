"""Out-of-sample scores of the ScanHD memories: every row scored by memories that never saw it.

k-fold by key: the memories that score a fold are rebuilt from the other folds only, so no
view of the row's own key (which shares its label) is in them. Rows whose parameters are not
levels of the profile have no label to learn from; they are scored but never trained on.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from flywheel.checks.triplets import Embeddings
from scanhd.arrays import FloatArray, IntArray
from scanhd.profile import SensorProfile
from scanhd.recommender import ScanHDRecommender
from scanhd.training import TrainingConfig


def out_of_fold_scores(
    profile: SensorProfile,
    embeddings: Embeddings,
    targets: IntArray,
    folds: IntArray,
    config: TrainingConfig,
) -> list[FloatArray]:
    """P score blocks ``(n, k_p)``; ``targets`` ``(n, P)`` with -1 rows never learned."""
    learnable = (targets >= 0).all(axis=1)
    blocks: list[FloatArray] = [
        np.zeros((len(embeddings), len(spec.levels)), np.float32) for spec in profile.parameters
    ]
    for fold in np.unique(folds):
        test = folds == fold
        train = ~test & learnable
        if not train.any():
            continue
        model = fit_memories(
            profile, embeddings.rows(np.flatnonzero(train)), targets[train], config
        )
        for block, scores in zip(
            blocks, model.scores(embeddings.images[test], embeddings.texts[test]), strict=True
        ):
            block[test] = scores
    return blocks


def fit_memories(
    profile: SensorProfile, embeddings: Embeddings, targets: IntArray, config: TrainingConfig
) -> ScanHDRecommender:
    """Memories trained on ``n`` rows with valid ``(n, P)`` level indices.

    They project the embeddings (the ``projection`` encoding): a check must not read the slots
    through readers trained on the very labels it checks.
    """
    projected = replace(config, encoding="projection")
    return projected.recommender(profile).fit(embeddings.images, embeddings.texts, targets)
