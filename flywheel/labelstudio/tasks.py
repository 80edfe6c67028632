"""Queue items as Label Studio tasks, each with one prediction pre-filling the parameters.

The prediction of a sample's item is the sample's own label (``model_version`` names where the
label came from; ``score`` is one minus the item's uncertainty, so the labels the checks doubt
most score lowest); that of a live item is the model's recommendation, scored by the mean
similarity of the chosen levels (clamped to Label Studio's 0..1). A level that is not in the
profile is left out of the prediction, so the reviewer has to choose one.
"""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session

from flywheel.labelstudio.config import CHECKS, CHOICES, IMAGE, INSTRUCTION, controls
from flywheel.labelstudio.items import Subject, subject_of
from flywheel.review import queue
from flywheel.store.models import ReviewItem
from flywheel.store.photos import PhotoStore
from scanhd.errors import InvalidConfigurationError
from scanhd.profile import SensorProfile


@dataclass(frozen=True)
class PhotoLinks:
    """How tasks show photos: the service's URL for a sample's photo, or the bytes inline."""

    store: PhotoStore
    url_prefix: str
    embed: bool = False

    def source(self, session: Session, item: ReviewItem, subject: Subject) -> str:
        # A live item has no sample, hence no photo URL: its photo always goes inline.
        if self.embed or item.sample_id is None:
            data, media_type = self.store.read(session, subject.photo_sha256)
            return f"data:{media_type};base64,{base64.b64encode(data).decode('ascii')}"
        return f"{self.url_prefix.rstrip('/')}/v1/samples/{item.sample_id}/photo"


@dataclass(frozen=True)
class Export:
    tasks: list[dict[str, Any]]
    queued: int
    """Items in the queue, of which ``tasks`` holds the first ``limit``."""


def export_tasks(
    session: Session, profile: SensorProfile, photos: PhotoLinks, *, limit: int
) -> Export:
    """The first ``limit`` claimable items, in the queue's order, as Label Studio tasks."""
    controls(profile)
    page = queue.list_queue(session, limit=limit)
    return Export([task_of(session, item, profile, photos) for item in page.items], page.count)


def task_of(
    session: Session, item: ReviewItem, profile: SensorProfile, photos: PhotoLinks
) -> dict[str, Any]:
    subject = subject_of(session, item)
    return {
        "data": {
            IMAGE: photos.source(session, item, subject),
            INSTRUCTION: subject.instruction,
            CHECKS: _checks_text(item),
            "item_id": item.id,
            "sample_id": item.sample_id,
            "recommendation_id": item.recommendation_id,
            "source": item.source,
            "round": item.round,
            "reasons": item.reasons,
            "suggestion": item.suggestion,
        },
        "predictions": [_prediction(item, subject, profile)],
    }


def _prediction(item: ReviewItem, subject: Subject, profile: SensorProfile) -> dict[str, Any]:
    result = []
    for spec in profile.parameters:
        value = subject.parameters.get(spec.name)
        try:
            spec.index_of(value)
        except InvalidConfigurationError:
            continue
        result.append(
            {
                "id": spec.name,
                "from_name": spec.name,
                "to_name": IMAGE,
                "type": CHOICES,
                "value": {"choices": [str(value)]},
            }
        )
    if subject.sample is not None:
        model_version, score = f"{subject.sample.provenance} label", 1.0 - item.uncertainty
    else:
        assert subject.record is not None
        chosen = subject.record.parameters
        similarities = [
            float(chosen[name]["scores"][str(chosen[name]["value"])]) for name in chosen
        ]
        model_version = subject.record.model_version
        score = sum(similarities) / len(similarities)
    return {"model_version": model_version, "score": min(1.0, max(0.0, score)), "result": result}


def _checks_text(item: ReviewItem) -> str:
    lines = [
        f"{reason.get('name', 'check')}: {reason.get('reason', '')}" for reason in item.reasons
    ]
    if item.suggestion is not None:
        lines.append(f"suggestion: {json.dumps(item.suggestion, sort_keys=True)}")
    return "\n".join(lines) or "no failing checks"
