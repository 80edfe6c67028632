"""The triplet store: samples, their status changes and revisions, each with an audit row.

Statuses move ``candidate`` -> ``needs_review`` -> ``canonical`` or ``rejected``; nothing is
deleted. A revision is a new sample whose ``revises`` names the one it replaces.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from flywheel.errors import InvalidInputError, NotFoundError
from flywheel.store.models import Photo, Sample, SampleEvent
from flywheel.store.notifications import RETRAIN_CHANNEL, notify
from flywheel.store.vocabulary import Provenance, SampleStatus, Split


@dataclass(frozen=True)
class SampleInput:
    instruction: str
    photo_sha256: str
    parameters: dict[str, Any]
    provenance: Provenance
    slots: dict[str, Any] | None = None
    key: str | None = None
    object_id: str | None = None
    attributes: dict[str, Any] | None = None
    split: Split = Split.TRAIN
    image_embedding: bytes | None = None


def add_sample(
    session: Session, sample: SampleInput, *, actor: str, reason: str, revises: str | None = None
) -> Sample:
    if sample.provenance not in set(Provenance):
        raise InvalidInputError(f"unknown provenance {sample.provenance!r}")
    row = Sample(
        instruction=sample.instruction,
        photo_sha256=sample.photo_sha256,
        parameters=sample.parameters,
        slots=sample.slots,
        provenance=sample.provenance,
        key=sample.key,
        object_id=sample.object_id,
        attributes=sample.attributes,
        split=sample.split,
        image_embedding=sample.image_embedding,
        status=SampleStatus.CANDIDATE,
        revises=revises,
    )
    session.add(row)
    session.flush()
    _audit(
        session,
        row,
        actor,
        "revised" if revises else "created",
        {"status": [None, SampleStatus.CANDIDATE], "parameters": [None, row.parameters]},
        reason,
    )
    return row


def set_status(
    session: Session, sample: Sample, status: SampleStatus, *, actor: str, reason: str
) -> None:
    if status not in set(SampleStatus):
        raise InvalidInputError(f"unknown status {status!r}")
    if status == sample.status:
        return
    _audit(session, sample, actor, "status", {"status": [sample.status, status]}, reason)
    sample.status = status
    session.flush()
    if status in (SampleStatus.CANONICAL, SampleStatus.REJECTED):
        notify(session, RETRAIN_CHANNEL)  # what the retrain trigger counts


def record_checks(session: Session, sample: Sample, results: list[dict[str, Any]]) -> None:
    """Keep the latest check results on the sample (the audit row keeps every run)."""
    failed = [result["name"] for result in results if not result["passed"]]
    _audit(session, sample, "checker", "checked", {"failed": failed}, None)
    sample.checks = results
    session.flush()


def revise(
    session: Session,
    sample: Sample,
    *,
    parameters: dict[str, Any] | None,
    instruction: str | None,
    actor: str,
    reason: str,
) -> Sample:
    """A new sample with the corrected content; the old one is rejected as superseded."""
    revision = add_sample(
        session,
        SampleInput(
            instruction=instruction if instruction is not None else sample.instruction,
            photo_sha256=sample.photo_sha256,
            parameters=parameters if parameters is not None else sample.parameters,
            provenance=Provenance.REVIEW,
            slots=sample.slots,
            key=sample.key,
            object_id=sample.object_id,
            attributes=sample.attributes,
            split=sample.split,
            image_embedding=sample.image_embedding,
        ),
        actor=actor,
        reason=reason,
        revises=sample.id,
    )
    set_status(
        session, sample, SampleStatus.REJECTED, actor=actor, reason=f"revised as {revision.id}"
    )
    return revision


def find_sample(session: Session, sample_id: str) -> Sample | None:
    """The sample of that id, if there is one."""
    return session.get(Sample, sample_id)


def get_sample(session: Session, sample_id: str) -> Sample:
    row = find_sample(session, sample_id)
    if row is None:
        raise NotFoundError("sample", sample_id)
    return row


@dataclass(frozen=True)
class SamplePage:
    samples: list[Sample]
    count: int
    """How many samples match the filters, over every page."""


def list_samples(
    session: Session,
    *,
    status: SampleStatus | None = None,
    provenance: Provenance | None = None,
    key: str | None = None,
    limit: int = 50,
    offset: int = 0,
) -> SamplePage:
    """The samples matching every filter given, newest first (then by id), one page of them."""
    conditions = [
        column == value
        for column, value in (
            (Sample.status, status),
            (Sample.provenance, provenance),
            (Sample.key, key),
        )
        if value is not None
    ]
    count = session.scalar(select(func.count()).select_from(Sample).where(*conditions)) or 0
    rows = session.scalars(
        select(Sample)
        .where(*conditions)
        .order_by(Sample.created_at.desc(), Sample.id)
        .limit(limit)
        .offset(offset)
    ).all()
    return SamplePage(list(rows), count)


def canonical_training(session: Session, *, exclude: Collection[str] = ()) -> list[Sample]:
    """The canonical training samples but those in ``exclude``, by id (what a retrain learns and
    the checks' reference is fitted on). With ``exclude`` only the ids are read first: a retrain
    usually adds a handful to thousands learned."""
    conditions: tuple[Any, ...] = (
        Sample.status == SampleStatus.CANONICAL,
        Sample.split == Split.TRAIN,
    )
    if exclude:
        ids = session.scalars(select(Sample.id).where(*conditions)).all()
        conditions = (Sample.id.in_([i for i in ids if i not in exclude]),)
    return list(session.scalars(select(Sample).where(*conditions).order_by(Sample.id)))


def holdout_ids(session: Session) -> list[str]:
    """The ids of the held-out samples, in order."""
    return list(
        session.scalars(select(Sample.id).where(Sample.split == Split.HOLDOUT).order_by(Sample.id))
    )


def holdout_samples(session: Session) -> list[Sample]:
    """The held-out samples, by id."""
    return list(
        session.scalars(select(Sample).where(Sample.split == Split.HOLDOUT).order_by(Sample.id))
    )


def samples_by_id(session: Session, ids: Collection[str]) -> list[Sample]:
    """The samples of ``ids`` that exist, by id."""
    return list(session.scalars(select(Sample).where(Sample.id.in_(ids)).order_by(Sample.id)))


def rejected_ids(session: Session) -> list[str]:
    """The ids of every rejected sample, in order."""
    return list(
        session.scalars(
            select(Sample.id).where(Sample.status == SampleStatus.REJECTED).order_by(Sample.id)
        )
    )


def canonical_with_media_types(session: Session) -> list[tuple[Sample, str]]:
    """Every canonical sample with its photo's media type, by key then id (the exported D*)."""
    rows = session.execute(
        select(Sample, Photo.media_type)
        .join(Photo, Photo.sha256 == Sample.photo_sha256)
        .where(Sample.status == SampleStatus.CANONICAL)
        .order_by(Sample.key, Sample.id)
    )
    return [(sample, media_type) for sample, media_type in rows]


def history(session: Session, sample_id: str) -> list[SampleEvent]:
    return list(
        session.scalars(
            select(SampleEvent)
            .where(SampleEvent.sample_id == sample_id)
            .order_by(SampleEvent.at, SampleEvent.id)
        )
    )


def _audit(
    session: Session,
    sample: Sample,
    actor: str,
    action: str,
    changes: dict[str, Any],
    reason: str | None,
) -> None:
    session.add(
        SampleEvent(sample_id=sample.id, actor=actor, action=action, changes=changes, reason=reason)
    )
