"""Queue items as Label Studio tasks, each with one prediction pre-filling the parameters.

The prediction of a sample's item is the sample's own label (``score`` is one minus the item's
uncertainty, so the labels the checks doubt most score lowest); that of a live item is the
model's recommendation, scored by the mean similarity of the chosen levels (clamped to Label
Studio's 0..1). A level that is not in the profile is left out of the prediction, so the
reviewer has to choose one. Label Studio pre-fills only the predictions of the project's one
model version, so every prediction of an export carries the active model's version, and where
each came from (``world label``, a model version) is the task's ``prediction_source``. Every
task names its export (``export_id``), so an import can refuse a file that mixes two.
"""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass
from datetime import timedelta
from typing import Any

from sqlalchemy.orm import Session

from flywheel.labelstudio.config import CHECKS, CHOICES, IMAGE, INSTRUCTION, controls
from flywheel.labelstudio.items import Subject, subject_of
from flywheel.store import review_items
from flywheel.store.models import ReviewItem, new_id
from flywheel.store.photo_links import PhotoSigner
from flywheel.store.photos import PhotoStore
from flywheel.store.versions import active_version
from scanhd.errors import InvalidConfigurationError
from scanhd.profile import SensorProfile


@dataclass(frozen=True)
class PhotoLinks:
    """How tasks show photos: a signed link to the service's photo of a sample, which a
    browser follows without an API key until it expires, or the bytes inline."""

    store: PhotoStore
    url_prefix: str
    signer: PhotoSigner
    lifetime: timedelta
    embed: bool = False

    def source(self, session: Session, item: ReviewItem, subject: Subject) -> str:
        # A live item has no sample, hence no photo URL: its photo always goes inline.
        if self.embed or item.sample_id is None:
            data, media_type = self.store.read(session, subject.photo_sha256)
            return f"data:{media_type};base64,{base64.b64encode(data).decode('ascii')}"
        link = self.signer.query(item.sample_id, self.lifetime)
        return f"{self.url_prefix.rstrip('/')}/v1/samples/{item.sample_id}/photo?{link}"


NO_ACTIVE_MODEL = "no active model"


@dataclass(frozen=True)
class Export:
    tasks: list[dict[str, Any]]
    queued: int
    """Items in the queue, of which ``tasks`` holds the first ``limit``."""
    export_id: str
    """The id every task's data carries."""


def export_tasks(
    session: Session, profile: SensorProfile, photos: PhotoLinks, *, limit: int
) -> Export:
    """The first ``limit`` claimable items, in the queue's order, as Label Studio tasks."""
    controls(profile)
    export_id = new_id()
    model_version = active_version(session) or NO_ACTIVE_MODEL
    page = review_items.list_queue(session, limit=limit)
    tasks = [
        task_of(session, item, profile, photos, export_id=export_id, model_version=model_version)
        for item in page.items
    ]
    return Export(tasks, page.count, export_id)


def task_of(
    session: Session,
    item: ReviewItem,
    profile: SensorProfile,
    photos: PhotoLinks,
    *,
    export_id: str,
    model_version: str,
) -> dict[str, Any]:
    subject = subject_of(session, item)
    prediction, source = _prediction(item, subject, profile)
    return {
        "data": {
            "export_id": export_id,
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
            "prediction_source": source,
        },
        "predictions": [{"model_version": model_version, **prediction}],
    }


def _prediction(
    item: ReviewItem, subject: Subject, profile: SensorProfile
) -> tuple[dict[str, Any], str]:
    """The prediction (its score and result) and where its levels came from."""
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
        source, score = f"{subject.sample.provenance} label", 1.0 - item.uncertainty
    else:
        assert subject.record is not None
        chosen = subject.record.parameters
        similarities = [
            float(chosen[name]["scores"][str(chosen[name]["value"])]) for name in chosen
        ]
        source = subject.record.model_version
        score = sum(similarities) / len(similarities)
    return {"score": min(1.0, max(0.0, score)), "result": result}, source


def _checks_text(item: ReviewItem) -> str:
    lines = [
        f"{reason.get('name', 'check')}: {reason.get('reason', '')}" for reason in item.reasons
    ]
    if item.suggestion is not None:
        lines.append(f"suggestion: {json.dumps(item.suggestion, sort_keys=True)}")
    return "\n".join(lines) or "no failing checks"
