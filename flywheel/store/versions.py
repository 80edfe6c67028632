"""Model versions in the database: artifact bytes, lineage, metrics and the active pointer."""

from __future__ import annotations

import hashlib
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, undefer

from flywheel.errors import ConflictError, NotFoundError
from flywheel.store.models import ActiveModel, ModelVersion, utc_now
from flywheel.store.notifications import MODEL_CHANNEL, notify

ACTIVE_ROW = 1


def add_version(
    session: Session, artifact: bytes, manifest: dict[str, Any], note: str | None = None
) -> ModelVersion:
    """Record a model artifact under the version its manifest names."""
    version = str(manifest["version"])
    if session.get(ModelVersion, version) is not None:
        raise ConflictError(f"model version {version} already exists")
    row = ModelVersion(
        version=version,
        parent=manifest.get("parent"),
        encoder_name=manifest["encoder"]["name"],
        encoder_fingerprint=manifest["encoder"]["fingerprint"],
        profile_name=manifest["profile"]["name"],
        samples=int(manifest["training"]["samples"]),
        metrics=manifest.get("metrics", {}),
        note=note,
        artifact_sha256=hashlib.sha256(artifact).hexdigest(),
        artifact=artifact,
    )
    session.add(row)
    session.flush()
    return row


def list_versions(session: Session) -> list[ModelVersion]:
    """Every version, newest first (artifacts not loaded)."""
    return list(session.scalars(select(ModelVersion).order_by(ModelVersion.created_at.desc())))


def get_version(session: Session, version: str, *, with_artifact: bool = False) -> ModelVersion:
    query = select(ModelVersion).where(ModelVersion.version == version)
    if with_artifact:
        query = query.options(undefer(ModelVersion.artifact))
    row = session.scalar(query)
    if row is None:
        raise NotFoundError("model version", version)
    return row


def active_version(session: Session) -> str | None:
    """The version that serves, or ``None`` before the first activation."""
    return session.scalar(select(ActiveModel.version).where(ActiveModel.id == ACTIVE_ROW))


def set_active(session: Session, version: str, actor: str) -> None:
    """Point the service at ``version`` (one row changes, so every replica sees one answer; their
    model followers are woken when it commits)."""
    get_version(session, version)
    row = session.get(ActiveModel, ACTIVE_ROW)
    if row is None:
        session.add(ActiveModel(id=ACTIVE_ROW, version=version, activated_by=actor))
    else:
        row.version, row.activated_at, row.activated_by = version, utc_now(), actor
    session.flush()
    notify(session, MODEL_CHANNEL)
