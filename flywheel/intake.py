"""What happens to a new triplet from the cells: checks, and the review queue when needed.

Feedback whose outcome was not ``ok`` or whose parameters differ from the recommendation always
goes to a reviewer (the scan itself says something was off); other feedback becomes canonical
when it passes every check. A live recommendation flagged ``review_recommended`` is queued too,
so a reviewer can label it, when the live review budget admits it (:mod:`flywheel.review.live`).
"""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

from flywheel.review import queue
from flywheel.review.refiner import Refiner, suggestion_for
from flywheel.review.routing import route_checked
from flywheel.review.verdicts import CheckSample
from flywheel.store import samples
from flywheel.store.models import Feedback, RecommendationRecord, ReviewItem, Sample
from flywheel.store.vocabulary import Outcome, ReviewSource, SampleStatus


def intake_feedback(
    session: Session,
    sample: Sample,
    feedback: Feedback,
    check_sample: CheckSample,
    actor: str,
    refiner: Refiner | None = None,
) -> ReviewItem | None:
    """Check a feedback triplet and route it; returns its queue item, if it got one."""
    results = check_sample(session, sample)
    trigger: list[dict[str, Any]] = []
    if feedback.outcome != Outcome.OK:
        trigger.append(
            {"name": "outcome", "passed": False, "reason": f"the scan came out {feedback.outcome}"}
        )
    if feedback.disagreements:
        trigger.append(
            {
                "name": "disagreement",
                "passed": False,
                "reason": "the cell used other levels than recommended for "
                + ", ".join(feedback.disagreements),
            }
        )
    if not trigger:
        return route_checked(session, sample, results, actor=actor, refiner=refiner)
    samples.record_checks(session, sample, results)
    failing = [result for result in results if not result["passed"]]
    reason = "; ".join(item["reason"] for item in trigger)
    samples.set_status(session, sample, SampleStatus.NEEDS_REVIEW, actor=actor, reason=reason)
    return queue.enqueue(
        session,
        source=ReviewSource.FEEDBACK,
        reasons=trigger + failing,
        uncertainty=1.0 if feedback.outcome != Outcome.OK else 0.5,
        sample_id=sample.id,
        suggestion=suggestion_for(refiner, sample, failing, outcome=feedback.outcome),
    )


def intake_recommendation(session: Session, record: RecommendationRecord) -> ReviewItem | None:
    """Queue a live recommendation whose margins were below the calibrated thresholds."""
    if not record.review_recommended:
        return None
    margins = {name: float(choice["margin"]) for name, choice in record.parameters.items()}
    closest = sorted(margins, key=margins.__getitem__)[:2]
    reason = "low confidence on " + ", ".join(
        f"{name} (margin {margins[name]:.3f})" for name in closest
    )
    return queue.enqueue(
        session,
        source=ReviewSource.LIVE,
        reasons=[{"name": "review_recommended", "passed": False, "reason": reason}],
        uncertainty=record.review_uncertainty,
        recommendation_id=record.id,
    )
