"""ScanHD wrapped as an evaluation method, beside the baselines.

The modality ablation uses the same recommender with one modality zeroed before the binding,
so the three ScanHD rows differ only in what they see.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, replace
from itertools import combinations
from typing import Any

import numpy as np

from scanhd.arrays import FloatArray, IntArray
from scanhd.baselines import BASELINES, Features, Method, build_baseline
from scanhd.errors import NotFittedError
from scanhd.intent.annotations import READ_SLOTS
from scanhd.intent.encoder import IntentEncoder
from scanhd.intent.readers import OBJECT, SIZE, SURFACE, Modalities
from scanhd.profile import SensorProfile
from scanhd.recommender import ScanHDRecommender
from scanhd.training import TrainingConfig

SCANHD_METHODS: dict[str, Modalities] = {
    "scanhd": "both",
    "scanhd_text_only": "text",
    "scanhd_obs_only": "image",
}
REFERENCES: tuple[str, ...] = ("scanhd_oracle_features", "ceiling_true_fields")
"""Reference rows, given the true slots, surface and size of the test side: not methods a cell could
run, but what the memories can hold and what the training keys allow."""
METHODS: tuple[str, ...] = (*SCANHD_METHODS, *BASELINES, *REFERENCES)


@dataclass
class ScanHDMethod:
    """ScanHD under the :class:`~scanhd.baselines.Method` protocol."""

    name: str
    profile: SensorProfile
    config: TrainingConfig

    def fit(self, features: Features, targets: IntArray) -> ScanHDMethod:
        recommender = self.config.recommender(self.profile)
        self.recommender_ = recommender.fit(
            features.images, features.texts, targets, features.annotations
        )
        return self

    def predict(self, features: Features) -> IntArray:
        if not hasattr(self, "recommender_"):
            raise NotFittedError(f"method '{self.name}' is not fitted; call fit() first")
        recommender: ScanHDRecommender = self.recommender_
        return recommender.predict(features.images, features.texts)


def build_method(
    name: str,
    profile: SensorProfile,
    config: TrainingConfig,
    seed: int,
    hyperparameters: dict[str, Any] | None = None,
) -> Method:
    """Any method of a report by name, seeded; a baseline with ``hyperparameters`` set."""
    if name in SCANHD_METHODS:
        modalities = SCANHD_METHODS[name]
        return ScanHDMethod(name, profile, replace(config, seed=seed, modalities=modalities))
    if name == "scanhd_oracle_features":
        return OracleFeaturesMethod(name, profile, replace(config, seed=seed))
    if name == "ceiling_true_fields":
        return FieldLookupCeiling(name)
    return build_baseline(name, seed, **(hyperparameters or {}))


ORACLE_FIELDS: tuple[str, ...] = (*READ_SLOTS, SURFACE, SIZE)
"""What the reference rows are given: the true slots read from the instruction and the target
region's surface and size, every input of the default world's label function."""


def _true_fields(features: Features, method: str) -> dict[str, list[str | None]]:
    annotations = features.annotations
    if annotations is None:
        raise ValueError(
            f"method '{method}' reads the true slots, surface and size: pass annotations"
        )
    fields: dict[str, list[str | None]] = {
        name: list(annotations.slots[name]) for name in READ_SLOTS
    }
    fields[SURFACE] = list(annotations.surfaces)
    fields[SIZE] = list(annotations.size_column())
    return fields


@dataclass
class OracleFeaturesMethod:
    """The capacity check: ScanHD's memories, readouts and decoding fed the true fields.

    The slots hypervector of one-hot posteriors of the true slots, surface and size (the
    object's block left empty), instead of posteriors read from embeddings. A value training
    never saw (a region no training key names) is encoded as nothing.
    """

    name: str
    profile: SensorProfile
    config: TrainingConfig

    def fit(self, features: Features, targets: IntArray) -> OracleFeaturesMethod:
        fields = _true_fields(features, self.name)
        self.vocabularies_ = {
            name: sorted({v for v in values if v is not None}) for name, values in fields.items()
        }
        self.vocabularies_[OBJECT] = []
        sizes = {name: max(1, len(values)) for name, values in self.vocabularies_.items()}
        self.encoder_ = IntentEncoder(self.config.dim, self.config.seed).fit_codebooks(sizes)
        recommender = replace(self.config, encoding="slots").recommender(self.profile)
        self.recommender_ = recommender.fit_encoded(self.encoder_, self._encode(fields), targets)
        return self

    def predict(self, features: Features) -> IntArray:
        if not hasattr(self, "recommender_"):
            raise NotFittedError(f"method '{self.name}' is not fitted; call fit() first")
        hypervectors = self._encode(_true_fields(features, self.name))
        recommender: ScanHDRecommender = self.recommender_
        return recommender.decode(recommender.scores_from_hypervectors(hypervectors))

    def _encode(self, fields: dict[str, list[str | None]]) -> FloatArray:
        n = len(next(iter(fields.values())))
        posteriors = {}
        for name, vocabulary in self.vocabularies_.items():
            one_hot = np.zeros((n, max(1, len(vocabulary))), dtype=np.float32)
            for row, value in enumerate(fields.get(name, [None] * n)):
                if value in vocabulary:
                    one_hot[row, vocabulary.index(value)] = 1.0
            posteriors[name] = one_hot
        return self.encoder_.encode_posteriors(posteriors)


@dataclass
class FieldLookupCeiling:
    """The learnable ceiling: the most specific consistent lookup over the true fields.

    For each parameter and test sample, the training samples that share the largest subset of
    its true fields (coverage, detail, target, surface, size; larger subsets first, in a fixed
    order)
    and agree on one level give that level; where no subset of training samples agrees, the
    most frequent level of those sharing the most fields. It knows nothing of the rules: only
    which values the training keys combine with which levels, which is all a learner can know
    from them once every field is read right.
    """

    name: str

    def fit(self, features: Features, targets: IntArray) -> FieldLookupCeiling:
        fields = _true_fields(features, self.name)
        rows = list(zip(*(fields[name] for name in ORACLE_FIELDS), strict=True))
        self.subsets_ = [
            subset
            for size in range(len(ORACLE_FIELDS), -1, -1)
            for subset in combinations(range(len(ORACLE_FIELDS)), size)
        ]
        self.tables_: list[dict[tuple[Any, ...], Counter[tuple[int, ...]]]] = []
        for subset in self.subsets_:
            table: dict[tuple[Any, ...], Counter[tuple[int, ...]]] = {}
            for row, label in zip(rows, np.asarray(targets), strict=True):
                table.setdefault(tuple(row[i] for i in subset), Counter())[tuple(label)] += 1
            self.tables_.append(table)
        self.n_parameters_ = np.asarray(targets).shape[1]
        return self

    def predict(self, features: Features) -> IntArray:
        if not hasattr(self, "tables_"):
            raise NotFittedError(f"method '{self.name}' is not fitted; call fit() first")
        fields = _true_fields(features, self.name)
        rows = list(zip(*(fields[name] for name in ORACLE_FIELDS), strict=True))
        out = np.zeros((len(rows), self.n_parameters_), dtype=np.int64)
        for r, row in enumerate(rows):
            for k in range(self.n_parameters_):
                out[r, k] = self._level(row, k)
        return out

    def _level(self, row: tuple[Any, ...], parameter: int) -> int:
        fallback: Counter[int] | None = None
        for subset, table in zip(self.subsets_, self.tables_, strict=True):
            seen = table.get(tuple(row[i] for i in subset))
            if seen is None:
                continue
            levels: Counter[int] = Counter()
            for label, count in seen.items():
                levels[label[parameter]] += count
            if len(levels) == 1:
                return next(iter(levels))
            fallback = fallback or levels
        return fallback.most_common(1)[0][0] if fallback else 0
