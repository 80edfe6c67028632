"""Training a recommender on a dataset: embed, split, fit, calibrate, refit, describe.

A share of the keys is held out to calibrate the review margins and to measure validation
metrics; the model that is saved is then refitted on every sample with the same
hyperparameters, keeping the calibrated margins.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from scanhd.arrays import FloatArray
from scanhd.dataset import MANIFEST, Dataset
from scanhd.encoders.base import Encoder
from scanhd.encoders.cache import EmbeddingCache
from scanhd.errors import DatasetError, ImageError
from scanhd.hyperparameters import Hyperparameters
from scanhd.intent.annotations import PHRASE_SLOTS, READ_SLOTS, Annotations
from scanhd.metrics import parameter_metrics
from scanhd.profile import SensorProfile
from scanhd.recommender import DEFAULT_REVIEW_PRECISION, ScanHDRecommender
from scanhd.splits import key_split


@dataclass(frozen=True)
class TrainingConfig(Hyperparameters):
    """A training run: the recommender's hyperparameters, with how its review margins are set.

    ``seed`` also seeds the split of the validation keys; ``review_precision`` is the target of
    :meth:`~scanhd.recommender.ScanHDRecommender.calibrate`.
    """

    validation_share: float = field(
        default=0.1,
        metadata={"help": "share of the keys held out to calibrate the review margins"},
    )
    review_precision: float = field(
        default=DEFAULT_REVIEW_PRECISION,
        metadata={"help": "how often an answer whose margins clear the review margins is right"},
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 < self.validation_share < 1:
            raise ValueError(
                f"validation_share must lie between 0 and 1, not {self.validation_share!r}"
            )
        if not 0 < self.review_precision <= 1:
            raise ValueError(f"review_precision must lie in (0, 1], not {self.review_precision!r}")

    def recommender(self, profile: SensorProfile) -> ScanHDRecommender:
        """An untrained recommender with these hyperparameters."""
        return ScanHDRecommender(profile, Hyperparameters(**self.to_json()))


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


def annotate(
    slots: Sequence[Mapping[str, str] | None],
    objects: Sequence[str | None],
    surfaces: Sequence[str | None],
    encoder: Encoder,
    embed_texts: Callable[[Sequence[str]], FloatArray],
    sizes: Sequence[str | None] = (),
    relit_images: FloatArray | None = None,
) -> Annotations:
    """The annotations of ``n`` samples, with the phrases of their phrase slots embedded by
    ``embed_texts`` (the encoder's, or a cache of it); ``sizes`` and the relit photos'
    embeddings ``(n, k, d_o)`` may be left out."""
    values = {
        name: [None if row is None else row.get(name) for row in slots] for name in READ_SLOTS
    }
    phrases = sorted({v for name in PHRASE_SLOTS for v in values[name] if v is not None})
    embedded = embed_texts(phrases) if phrases else np.zeros((0, encoder.text_dim), np.float32)
    return Annotations(
        values,
        list(objects),
        list(surfaces),
        dict(zip(phrases, embedded, strict=True)),
        tuple(getattr(encoder, "text_blocks", (encoder.text_dim,))),
        list(sizes) if any(size is not None for size in sizes) else (),
        relit_images,
    )


def annotate_dataset(
    dataset: Dataset,
    encoder: Encoder,
    cache: EmbeddingCache,
    hyperparameters: Hyperparameters | None = None,
    *,
    progress: bool = False,
) -> Annotations:
    """:func:`annotate` for every sample of a dataset in the manifest format, with the relit
    photos the photo reader of ``hyperparameters`` learns from (none by default)."""
    relit = None
    if hyperparameters is not None and hyperparameters.relit_views:
        relit = cache.embed_relit_images(
            [sample.image for sample in dataset],
            hyperparameters.relit_views,
            hyperparameters.relighting_strength,
            progress=progress,
        )
    return annotate(
        [sample.slots for sample in dataset],
        dataset.column("object"),
        dataset.column("surface"),
        encoder,
        cache.embed_texts,
        [sample.size for sample in dataset],
        relit,
    )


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
    dataset.require_two_keys("training (some keys are held out to calibrate on)")
    images, texts = embed_dataset(dataset, cache, progress=progress)
    annotations = annotate_dataset(dataset, encoder, cache, config, progress=progress)
    train_rows, validation_rows = key_split(
        dataset.column("key"), config.validation_share, config.seed
    )
    probe = config.recommender(profile).fit(
        images[train_rows],
        texts[train_rows],
        dataset.targets[train_rows],
        annotations.select(train_rows),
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
    final = (
        config.recommender(profile)
        .fit(images, texts, dataset.targets, annotations)
        .copy_review_thresholds(probe)
    )
    metrics = {
        "validation": validation,
        "validation_samples": len(validation_rows),
        "review_thresholds": dict(zip(profile.names, map(float, thresholds), strict=True)),
        "config": asdict(config),
        "encoder": encoder.name,
    }
    return TrainingResult(final, metrics)
