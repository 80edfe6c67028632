"""What each model version learned and unlearned: a row per sample and action, with the weights
an incremental retrain learned it with."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from sqlalchemy import select
from sqlalchemy.orm import Session

from flywheel.store.models import Contribution
from flywheel.store.vocabulary import ContributionAction

Action = tuple[str, ContributionAction, list[float] | None]
"""A sample, what a version did with it, and the weights an incremental retrain learned it with
(``None`` when it has none: unlearned, or learned inside a full fit)."""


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


def record(session: Session, model_version: str, actions: Iterable[Action]) -> None:
    """Record what ``model_version`` learned and unlearned, a row per :data:`Action`."""
    session.add_all(
        Contribution(
            sample_id=sample_id, model_version=model_version, action=action, weights=weights
        )
        for sample_id, action, weights in actions
    )
