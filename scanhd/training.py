"""Training a recommender on a dataset: embed, split, fit, calibrate, refit, describe.

A share of the keys is held out to calibrate the review margins and to measure validation
metrics; the model that is saved is then refitted on every sample with the same
hyperparameters, keeping the calibrated margins.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Literal

from scanhd.dataset import MANIFEST, Dataset
from scanhd.encoders.base import Encoder, FloatArray
from scanhd.encoders.cache import EmbeddingCache
from scanhd.errors import DatasetError, ImageError
from scanhd.hd.configurations import DEFAULT_UNKNOWN_PENALTY
from scanhd.hd.encoding import (
    DEFAULT_BINDING,
    DEFAULT_IMAGE_OFFSET,
    DEFAULT_UNIMODAL_SHARE,
    Binding,
)
from scanhd.hd.memory import DEFAULT_MARGIN
from scanhd.metrics import parameter_metrics
from scanhd.profile import SensorProfile
from scanhd.recommender import (
    DEFAULT_READOUTS,
    DEFAULT_REVIEW_PRECISION,
    Readouts,
    ScanHDRecommender,
)
from scanhd.splits import key_split


@dataclass(frozen=True)
class TrainingConfig:
    """Hyperparameters of a training run."""

    dim: int = 10_000
    binding: Binding = DEFAULT_BINDING
    unimodal_share: float = DEFAULT_UNIMODAL_SHARE
    image_offset: float = DEFAULT_IMAGE_OFFSET
    learning_rate: float = 0.05
    epochs: int = 20
    batch_size: int = 16
    margin: float = DEFAULT_MARGIN
    seed: int = 0
    unknown_penalty: float = DEFAULT_UNKNOWN_PENALTY
    readouts: Readouts = DEFAULT_READOUTS
    validation_share: float = 0.1
    review_precision: float = DEFAULT_REVIEW_PRECISION

    def recommender(
        self, profile: SensorProfile, modalities: Literal["both", "image", "text"] = "both"
    ) -> ScanHDRecommender:
        """An untrained recommender with these hyperparameters, seeing ``modalities``."""
        return ScanHDRecommender(
            profile,
            modalities=modalities,
            dim=self.dim,
            binding=self.binding,
            unimodal_share=self.unimodal_share,
            image_offset=self.image_offset,
            learning_rate=self.learning_rate,
            epochs=self.epochs,
            batch_size=self.batch_size,
            margin=self.margin,
            seed=self.seed,
            unknown_penalty=self.unknown_penalty,
            readouts=self.readouts,
        )


@dataclass(frozen=True)
class TrainingResult:
    recommender: ScanHDRecommender
    metrics: dict[str, Any]
    """Validation metrics, review thresholds and the configuration, for the manifest."""


def embed_dataset(
    dataset: Dataset, cache: EmbeddingCache, *, progress: bool = True
) -> tuple[FloatArray, FloatArray]:
    """Image and text embeddings of every sample: ``(n, d_o)``, ``(n, d_t)``.

    A photo that cannot be read or decoded stops the run with its manifest line named.
    """
    try:
        images = cache.embed_images([sample.image for sample in dataset], progress=progress)
    except ImageError as error:
        line = dataset.line_of_image(error.source)
        raise DatasetError(str(dataset.root / MANIFEST), str(error), line, "image") from error
    texts = cache.embed_texts([sample.instruction for sample in dataset], progress=progress)
    return images, texts


def train(
    dataset: Dataset,
    profile: SensorProfile,
    encoder: Encoder,
    cache: EmbeddingCache,
    config: TrainingConfig,
    *,
    progress: bool = True,
) -> TrainingResult:
    """Train on ``dataset`` and return the recommender with its validation report."""
    images, texts = embed_dataset(dataset, cache, progress=progress)
    train_rows, validation_rows = key_split(
        dataset.column("key"), config.validation_share, config.seed
    )
    probe = config.recommender(profile).fit(
        images[train_rows], texts[train_rows], dataset.targets[train_rows]
    )
    thresholds = probe.calibrate(
        images[validation_rows],
        texts[validation_rows],
        dataset.targets[validation_rows],
        config.review_precision,
    )
    validation = parameter_metrics(
        profile,
        dataset.targets[validation_rows],
        probe.predict(images[validation_rows], texts[validation_rows]),
    )
    final = config.recommender(profile).fit(images, texts, dataset.targets)
    final.review_thresholds_ = thresholds
    metrics = {
        "validation": validation,
        "validation_samples": len(validation_rows),
        "review_thresholds": dict(zip(profile.names, map(float, thresholds), strict=True)),
        "config": asdict(config),
        "encoder": encoder.name,
    }
    return TrainingResult(final, metrics)
