"""Where a checked sample goes: canonical if every check passes, else to the review queue."""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

from flywheel.review import queue
from flywheel.review.refiner import Refiner, suggestion_for
from flywheel.store import samples
from flywheel.store.models import ReviewItem, Sample
from flywheel.store.vocabulary import ReviewSource, SampleStatus


def route_checked(
    session: Session,
    sample: Sample,
    results: list[dict[str, Any]],
    *,
    actor: str,
    round_: int = 0,
    round_limit: int | None = None,
    refiner: Refiner | None = None,
) -> ReviewItem | None:
    """Record the results; returns the queue item when the sample needs a reviewer.

    A sample that still fails after ``round_limit`` review rounds is rejected instead.
    """
    samples.record_checks(session, sample, results)
    failing = [result for result in results if not result["passed"]]
    if not failing:
        samples.set_status(
            session, sample, SampleStatus.CANONICAL, actor=actor, reason="passes every check"
        )
        return None
    names = ", ".join(result["name"] for result in failing)
    if round_limit is not None and round_ >= round_limit:
        reason = f"still fails {names} after {round_} review rounds"
        samples.set_status(session, sample, SampleStatus.REJECTED, actor=actor, reason=reason)
        return None
    samples.set_status(
        session, sample, SampleStatus.NEEDS_REVIEW, actor=actor, reason=f"fails {names}"
    )
    return queue.enqueue(
        session,
        source=ReviewSource.CHECK,
        reasons=failing,
        uncertainty=max(float(result.get("score") or 0.0) for result in failing),
        sample_id=sample.id,
        round_=round_,
        suggestion=suggestion_for(refiner, sample, failing),
    )
