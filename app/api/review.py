"""The expert review queue (role ``reviewer``): list, claim, release, decide."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.concurrency import run_in_threadpool
from sqlalchemy.orm import Session

from app.deps import ReviewerCaller, SessionDep, StateDep
from app.error_responses import errors
from app.public import review_item_public, verdict_public
from app.reviewing import deciding
from app.schemas import (
    MAX_OFFSET,
    ReviewItemPublic,
    ReviewQueuePublic,
    VerdictCreate,
    VerdictPublic,
)
from app.state import ServiceState
from flywheel.review import queue
from flywheel.review.verdicts import FeedbackNote, VerdictInput
from flywheel.store.database import transaction
from flywheel.store.keys import Caller
from flywheel.store.models import ReviewItem
from flywheel.store.review_items import ItemRows, get_item, item_rows, items_rows, list_queue

router = APIRouter(prefix="/v1/review", tags=["review"])


def item_public(session: Session, item: ReviewItem) -> ReviewItemPublic:
    return rows_public(item_rows(session, item))


def rows_public(rows: ItemRows) -> ReviewItemPublic:
    return review_item_public(rows.item, rows.sample, rows.recommendation)


@router.get(
    "/queue",
    response_model=ReviewQueuePublic,
    summary="Items waiting for a reviewer, by priority then uncertainty",
    responses=errors(401, 403, 503),
)
def read_queue(
    session: SessionDep,
    caller: ReviewerCaller,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET)] = 0,
) -> ReviewQueuePublic:
    page = list_queue(session, limit=limit, offset=offset)
    return ReviewQueuePublic(
        data=[rows_public(rows) for rows in items_rows(session, page.items)], count=page.count
    )


@router.get(
    "/{item_id}",
    response_model=ReviewItemPublic,
    summary="One review item with its sample, checks and suggestion",
    responses=errors(401, 403, 404, 503),
)
def read_item(item_id: str, session: SessionDep, caller: ReviewerCaller) -> ReviewItemPublic:
    return item_public(session, get_item(session, item_id))


@router.post(
    "/{item_id}/claim",
    response_model=ReviewItemPublic,
    summary="Take the item for a while (a lease); 409 if someone else holds it",
    responses=errors(401, 403, 404, 409, 503),
)
def claim_item(item_id: str, state: StateDep, caller: ReviewerCaller) -> ReviewItemPublic:
    with transaction(state.sessions) as session:
        item = queue.claim(session, item_id, caller.name, state.settings.review_lease())
        return item_public(session, item)


@router.post(
    "/{item_id}/release",
    response_model=ReviewItemPublic,
    summary="Give the item back to the queue (skip)",
    responses=errors(401, 403, 404, 409, 503),
)
def release_item(item_id: str, state: StateDep, caller: ReviewerCaller) -> ReviewItemPublic:
    with transaction(state.sessions) as session:
        return item_public(session, queue.release(session, item_id, caller.name))


@router.post(
    "/{item_id}/verdict",
    response_model=VerdictPublic,
    summary="Accept, revise or reject the item you hold",
    responses=errors(401, 403, 404, 409, 422, 503),
)
async def submit_verdict(
    item_id: str, body: VerdictCreate, state: StateDep, caller: ReviewerCaller
) -> VerdictPublic:
    """A revision goes back through the consistency checks: it becomes canonical when it
    passes, and comes back to the queue (one round further) when it does not."""
    return await run_in_threadpool(_decide, state, item_id, body, caller)


def verdict_input(body: VerdictCreate) -> VerdictInput:
    return VerdictInput(
        decision=body.decision,
        parameters=body.parameters,
        instruction=body.instruction,
        feedback=tuple(FeedbackNote(note.criterion, note.note) for note in body.feedback),
    )


def _decide(
    state: ServiceState, item_id: str, body: VerdictCreate, caller: Caller
) -> VerdictPublic:
    with deciding(state, item_id, caller.name, verdict_input(body)) as outcome:
        return verdict_public(outcome)
