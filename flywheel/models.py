"""Training a complete model artifact from a dataset (the CLI's ``train`` and the first start)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from scanhd import artifact
from scanhd.dataset import Dataset
from scanhd.encoders.base import Encoder
from scanhd.encoders.cache import EmbeddingCache
from scanhd.profile import SensorProfile
from scanhd.recommender import ScanHDRecommender
from scanhd.training import TrainingConfig, train


@dataclass(frozen=True)
class TrainedModel:
    recommender: ScanHDRecommender
    manifest: dict[str, Any]

    @property
    def version(self) -> str:
        return str(self.manifest["version"])

    def to_bytes(self) -> bytes:
        return artifact.to_bytes(self.recommender, self.manifest)

    @property
    def validation_exact(self) -> float:
        return float(self.manifest["metrics"]["validation"]["average"]["exact"])


def train_model(
    dataset: Dataset,
    profile: SensorProfile,
    encoder: Encoder,
    cache: EmbeddingCache,
    config: TrainingConfig,
    *,
    progress: bool = True,
    parent: str | None = None,
) -> TrainedModel:
    """Embed, train and describe a model; the manifest is ready for an artifact."""
    result = train(dataset, profile, encoder, cache, config, progress=progress)
    manifest = artifact.build_manifest(
        result.recommender,
        encoder_name=encoder.name,
        encoder_fingerprint=encoder.fingerprint(),
        image_dim=encoder.image_dim,
        text_dim=encoder.text_dim,
        data_hash=dataset.content_hash,
        samples=len(dataset),
        metrics=result.metrics,
        parent=parent,
    )
    return TrainedModel(result.recommender, manifest)
