"""What each model version learned and unlearned: a row per sample and action, with the weights
an incremental retrain learned it with."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import select
from sqlalchemy.orm import Session

from flywheel.store.models import Contribution


def any_recorded(session: Session, versions: Sequence[str]) -> bool:
    """Whether any of ``versions`` recorded a sample it learned or unlearned."""
    found = session.scalar(
        select(Contribution.sample_id).where(Contribution.model_version.in_(versions)).limit(1)
    )
    return found is not None


def contributions_of(session: Session, versions: Sequence[str]) -> list[Contribution]:
    """Every row recorded by one of ``versions``."""
    return list(
        session.scalars(select(Contribution).where(Contribution.model_version.in_(versions)))
    )
