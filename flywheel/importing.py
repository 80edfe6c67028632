"""Bringing a dataset (the default world, or a plant's manifest) into the triplet store.

Photos are stored content-addressed, embeddings are kept with each sample, a fixed share of
keys becomes the held-out set that scores candidate models, and every sample goes through the
consistency checks: passing ones become canonical, failing ones wait for a reviewer.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session, sessionmaker
from tqdm import tqdm

from flywheel.review.routing import route_checked
from flywheel.store import contributions, samples
from flywheel.store.database import transaction
from flywheel.store.models import Sample
from flywheel.store.photos import PhotoStore
from flywheel.store.vocabulary import ContributionAction, Provenance, Split
from scanhd.arrays import FloatArray, IntArray
from scanhd.dataset import Dataset
from scanhd.images import read_image_bytes
from scanhd.splits import key_split

CheckBatch = Callable[[Sequence[Sample], FloatArray], list[list[dict[str, Any]]]]
"""Consistency checks over stored samples and their image embeddings ``(n, d_o)``: each
sample's results as JSON ``{name, passed, reason, score}``."""

HOLDOUT_SHARE = 0.1


@dataclass(frozen=True)
class ImportSummary:
    samples: int
    canonical: int
    needs_review: int
    holdout: int


def training_rows(
    keys: Sequence[str], holdout_share: float = HOLDOUT_SHARE, seed: int = 0
) -> IntArray:
    """Rows whose key is not held out; every view of a key is on one side."""
    train, _ = key_split(keys, holdout_share, seed)
    return train


def import_dataset(
    sessions: sessionmaker[Session],
    photos: PhotoStore,
    dataset: Dataset,
    image_embeddings: FloatArray,
    *,
    provenance: Provenance,
    actor: str,
    check: CheckBatch | None = None,
    learned_by: str | None = None,
    holdout_share: float = HOLDOUT_SHARE,
    seed: int = 0,
    progress: bool = True,
) -> ImportSummary:
    """Store every sample of ``dataset``; ``learned_by`` names a model already trained on it.

    ``image_embeddings`` ``(n, d_o)`` are the dataset's photo embeddings in sample order; the
    photos were decoded to compute them, so they are stored without decoding them again.
    """
    dataset.require_two_keys("an import (some keys are held out to score retrains)")
    keys = dataset.column("key")
    train = set(training_rows(keys, holdout_share, seed).tolist())
    holdout = {key for row, key in enumerate(keys) if row not in train}
    stored: list[Sample] = []
    with transaction(sessions) as session:
        for index, item in enumerate(
            tqdm(dataset.samples, desc="import", unit="sample", disable=not progress)
        ):
            data = read_image_bytes(item.image)
            sha256 = photos.put(session, data)
            row = samples.add_sample(
                session,
                samples.SampleInput(
                    instruction=item.instruction,
                    photo_sha256=sha256,
                    parameters=dict(item.parameters),
                    provenance=provenance,
                    slots=dict(item.slots),
                    key=item.key,
                    object_id=item.object,
                    attributes={
                        "category": item.category,
                        "surface": item.surface,
                        "position": item.position,
                        "rotation": item.rotation,
                        "lighting": item.lighting,
                        **({} if item.size is None else {"size": item.size}),
                    },
                    split=Split.HOLDOUT if item.key in holdout else Split.TRAIN,
                    image_embedding=image_embeddings[index].tobytes(),
                ),
                actor=actor,
                reason=f"imported from {dataset.root} ({item.id})",
            )
            stored.append(row)
        if learned_by is not None:
            contributions.record(
                session,
                learned_by,
                (
                    (row.id, ContributionAction.LEARNED, None)
                    for row in stored
                    if row.split == Split.TRAIN
                ),
            )
        results = check(stored, image_embeddings) if check is not None else None
        canonical = needs_review = 0
        for index, row in enumerate(stored):
            if results is None:
                continue
            if route_checked(session, row, results[index], actor=actor) is None:
                canonical += 1
            else:
                needs_review += 1
    return ImportSummary(
        len(stored), canonical, needs_review, sum(r.split == Split.HOLDOUT for r in stored)
    )
