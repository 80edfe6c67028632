"""What review items are about and what was last decided on them, read for the review pages and
the review API: a fixed number of queries whatever the number of items."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from flywheel.store.models import RecommendationRecord, ReviewItem, Sample, Verdict


@dataclass(frozen=True)
class ItemRows:
    """A review item with what it is about: a stored sample or a live recommendation."""

    item: ReviewItem
    sample: Sample | None
    recommendation: RecommendationRecord | None

    @property
    def subject(self) -> Sample | RecommendationRecord:
        """The sample, or for a live item the recommendation (both have photo and instruction)."""
        subject = self.sample or self.recommendation
        assert subject is not None
        return subject


def item_rows(session: Session, item: ReviewItem) -> ItemRows:
    """One item's rows (:func:`items_rows` of one)."""
    return items_rows(session, [item])[0]


def items_rows(session: Session, items: Sequence[ReviewItem]) -> list[ItemRows]:
    """Each item's rows, in the items' order: one query for the samples and one for the
    recommendations, however many items there are."""
    sample_ids = {item.sample_id for item in items if item.sample_id}
    recommendation_ids = {item.recommendation_id for item in items if item.recommendation_id}
    found_samples = (
        {row.id: row for row in session.scalars(select(Sample).where(Sample.id.in_(sample_ids)))}
        if sample_ids
        else {}
    )
    found_recommendations = (
        {
            row.id: row
            for row in session.scalars(
                select(RecommendationRecord).where(RecommendationRecord.id.in_(recommendation_ids))
            )
        }
        if recommendation_ids
        else {}
    )
    return [
        ItemRows(
            item,
            found_samples.get(item.sample_id) if item.sample_id else None,
            found_recommendations.get(item.recommendation_id) if item.recommendation_id else None,
        )
        for item in items
    ]


def last_verdict(session: Session, item_id: str) -> tuple[Verdict, Sample | None] | None:
    """The newest verdict on ``item_id`` and the sample it left (the revision, else the item's
    sample); ``None`` when the item has no verdict."""
    verdict = session.scalar(
        select(Verdict).where(Verdict.item_id == item_id).order_by(Verdict.created_at.desc())
    )
    if verdict is None:
        return None
    sample_id = verdict.revision_id or verdict.sample_id
    return verdict, session.get(Sample, sample_id) if sample_id else None


def last_group_decisions(session: Session, key: str) -> list[str]:
    """The decision on each view of ``key`` that its last closing settled (the views closed at
    the group's newest ``closed_at``); empty when none was closed."""
    closed = (
        select(func.max(ReviewItem.closed_at)).where(ReviewItem.group_key == key).scalar_subquery()
    )
    return list(
        session.scalars(
            select(Verdict.decision)
            .join(ReviewItem, ReviewItem.id == Verdict.item_id)
            .where(ReviewItem.group_key == key, ReviewItem.closed_at == closed)
        )
    )
