"""ScanHD wrapped as an evaluation method, beside the baselines.

The modality ablation uses the same recommender with one modality zeroed before the binding,
so the three ScanHD rows differ only in what they see.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

from scanhd.baselines import BASELINES, Features, Method, build_baseline
from scanhd.errors import NotFittedError
from scanhd.profile import SensorProfile
from scanhd.recommender import IntArray, ScanHDRecommender
from scanhd.training import TrainingConfig

SCANHD_METHODS: dict[str, Literal["both", "image", "text"]] = {
    "scanhd": "both",
    "scanhd_text_only": "text",
    "scanhd_obs_only": "image",
}
METHODS: tuple[str, ...] = (*SCANHD_METHODS, *BASELINES)


@dataclass
class ScanHDMethod:
    """ScanHD under the :class:`~scanhd.baselines.Method` protocol."""

    name: str
    profile: SensorProfile
    config: TrainingConfig
    modalities: Literal["both", "image", "text"] = "both"

    def fit(self, features: Features, targets: IntArray) -> ScanHDMethod:
        recommender = self.config.recommender(self.profile, self.modalities)
        self.recommender_ = recommender.fit(
            features.images, features.texts, targets, features.annotations
        )
        return self

    def predict(self, features: Features) -> IntArray:
        if not hasattr(self, "recommender_"):
            raise NotFittedError(f"method '{self.name}' is not fitted; call fit() first")
        recommender: ScanHDRecommender = self.recommender_
        return recommender.predict(features.images, features.texts)


def build_method(name: str, profile: SensorProfile, config: TrainingConfig, seed: int) -> Method:
    """Any method of a report by name, seeded."""
    if name in SCANHD_METHODS:
        return ScanHDMethod(name, profile, replace(config, seed=seed), SCANHD_METHODS[name])
    return build_baseline(name, seed)
