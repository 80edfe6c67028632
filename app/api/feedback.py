"""``POST /v1/feedback``: what the cell used and how the scan came out."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.deps import CellCaller, StateDep
from app.error_responses import errors
from app.public import feedback_public
from app.schemas import FeedbackCreate, FeedbackPublic
from app.state import ServiceState
from flywheel.intake import intake_feedback
from flywheel.store import samples
from flywheel.store.database import transaction
from flywheel.store.keys import Caller
from flywheel.store.models import Feedback
from flywheel.store.records import FeedbackInput, record_feedback

router = APIRouter(prefix="/v1/feedback", tags=["feedback"])


@router.post(
    "",
    response_model=FeedbackPublic,
    status_code=201,
    summary="Report the parameters used and the scan's outcome",
    responses=errors(401, 403, 404, 422, 503),
)
async def create_feedback(
    body: FeedbackCreate, caller: CellCaller, state: StateDep
) -> FeedbackPublic:
    """The feedback becomes a candidate triplet of the flywheel; ``disagreements`` names the
    parameters that differ from the recommendation. A repeated ``client_feedback_id`` from the
    same key returns the first feedback. A cell key reports only on the recommendations it asked
    for, unless it was granted every cell's; another cell's recommendation is not found (404)."""
    return await run_in_threadpool(_record, state, body, caller)


def _record(state: ServiceState, body: FeedbackCreate, caller: Caller) -> FeedbackPublic:
    feedback = FeedbackInput(
        recommendation_id=body.recommendation_id,
        parameters_used=body.parameters_used,
        outcome=body.outcome,
        note=body.note,
        client_feedback_id=body.client_feedback_id,
    )

    def stored(session: Session) -> tuple[Feedback, bool]:
        return record_feedback(
            session,
            state.profile,
            feedback,
            key_id=caller.key_id,
            actor=caller.name,
            of_key=caller.recommendations_of,
        )

    try:
        with transaction(state.sessions) as session:
            row, new = stored(session)
            if new:
                sample = samples.get_sample(session, row.sample_id)
                intake_feedback(
                    session,
                    sample,
                    row,
                    state.checker.check_sample,
                    caller.name,
                    state.refiner,
                )
            return feedback_public(row)
    except IntegrityError:
        # The same client_feedback_id raced in concurrently: answer with the stored one.
        with transaction(state.sessions) as session:
            return feedback_public(stored(session)[0])
