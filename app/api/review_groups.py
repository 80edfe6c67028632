"""The review queue by key (role ``reviewer``): the views of one key listed, claimed and decided
together, and the bulk accept of a filtered selection."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.concurrency import run_in_threadpool
from sqlalchemy.orm import Session

from app.api.review import verdict_input
from app.deps import ReviewerCaller, SessionDep, StateDep
from app.error_responses import errors
from app.public import review_item_public, verdict_public
from app.reviewing import accepting, deciding_group
from app.schemas import (
    MAX_OFFSET,
    BulkAcceptCreate,
    BulkAcceptPublic,
    GroupVerdictCreate,
    GroupVerdictPublic,
    QueueSort,
    ReviewGroupPublic,
    ReviewGroupsPublic,
)
from app.state import ServiceState
from flywheel.review import groups
from flywheel.review.verdicts import FeedbackNote, ViewVerdict
from flywheel.store.database import transaction
from flywheel.store.keys import Caller
from flywheel.store.models import utc_now
from flywheel.store.review_items import ItemRows, items_rows
from flywheel.store.vocabulary import ReviewSource

router = APIRouter(prefix="/v1/review/groups", tags=["review"])

Text = Annotated[str | None, Query(min_length=1, max_length=100)]


def group_public(session: Session, group: groups.ReviewGroup) -> ReviewGroupPublic:
    return groups_public(session, [group])[0]


def groups_public(session: Session, shown: Sequence[groups.ReviewGroup]) -> list[ReviewGroupPublic]:
    """Each group as the API shows it, the rows of all their views read in one batch."""
    rows = iter(items_rows(session, [item for group in shown for item in group.items]))
    return [_group_public(group, [next(rows) for _ in group.items]) for group in shown]


def _group_public(group: groups.ReviewGroup, views: list[ItemRows]) -> ReviewGroupPublic:
    now = utc_now()
    expiries = [item.lease_expires_at for item in group.items if item.lease_expires_at]
    holder, closest = group.holder(now), group.closest
    return ReviewGroupPublic(
        key=group.key,
        object_id=group.object_id,
        cells=sorted(group.cells),
        sources=sorted(group.sources),
        criteria=sorted(group.criteria),
        priority=group.priority,
        margin=closest.margin if closest is not None else None,
        margin_parameter=closest.parameter if closest is not None else None,
        claimed_by=holder,
        lease_expires_at=min(expiries) if holder is not None and expiries else None,
        views=[review_item_public(rows.item, rows.sample, rows.recommendation) for rows in views],
    )


@router.get(
    "",
    response_model=ReviewGroupsPublic,
    summary="Keys waiting for a reviewer, each with all its undecided views; filtered, sorted",
    responses=errors(401, 403, 422, 503),
)
def read_groups(
    session: SessionDep,
    caller: ReviewerCaller,
    source: Annotated[ReviewSource | None, Query()] = None,
    criterion: Annotated[str | None, Query(min_length=1, max_length=50)] = None,
    object_id: Text = None,
    cell_id: Text = None,
    sort: QueueSort = "priority",
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET)] = 0,
) -> ReviewGroupsPublic:
    """``sort=priority``: the most urgent source and the most failing checks first;
    ``sort=margin``: the keys the model is least sure of first. A filter keeps a key when
    any of its views matches."""
    selection = groups.QueueFilter(source, criterion, object_id, cell_id)
    page = groups.list_groups(session, selection, sort=sort, limit=limit, offset=offset)
    return ReviewGroupsPublic(data=groups_public(session, page.groups), count=page.count)


@router.post(
    "/accept",
    response_model=BulkAcceptPublic,
    summary="Accept every view of every claimable key the filters select",
    responses=errors(401, 403, 422, 503),
)
async def accept_selection(
    body: BulkAcceptCreate, state: StateDep, caller: ReviewerCaller
) -> BulkAcceptPublic:
    """Each key is claimed and accepted in a transaction of its own, with a verdict and audit
    rows per view as a single verdict writes them; a key someone holds is skipped."""
    selection = groups.QueueFilter(body.source, body.criterion, body.object_id, body.cell_id)
    feedback = tuple(FeedbackNote(note.criterion, note.note) for note in body.feedback)
    outcome = await run_in_threadpool(accepting, state, selection, caller.name, feedback)
    return BulkAcceptPublic(accepted=outcome.accepted, skipped=outcome.skipped)


@router.get(
    "/{key}",
    response_model=ReviewGroupPublic,
    summary="One key's undecided views",
    responses=errors(401, 403, 404, 409, 503),
)
def read_group(key: str, session: SessionDep, caller: ReviewerCaller) -> ReviewGroupPublic:
    return group_public(session, groups.get_group(session, key))


@router.post(
    "/{key}/claim",
    response_model=ReviewGroupPublic,
    summary="Take every view of the key (a lease); 409 if someone holds any of them",
    responses=errors(401, 403, 404, 409, 503),
)
def claim_group(key: str, state: StateDep, caller: ReviewerCaller) -> ReviewGroupPublic:
    with transaction(state.sessions) as session:
        group = groups.claim_group(session, key, caller.name, state.settings.review_lease())
        return group_public(session, group)


@router.post(
    "/{key}/release",
    response_model=ReviewGroupPublic,
    summary="Give the key's views back to the queue (skip)",
    responses=errors(401, 403, 404, 409, 503),
)
def release_group(key: str, state: StateDep, caller: ReviewerCaller) -> ReviewGroupPublic:
    with transaction(state.sessions) as session:
        return group_public(session, groups.release_group(session, key, caller.name))


@router.post(
    "/{key}/verdict",
    response_model=GroupVerdictPublic,
    summary="One verdict for every view of the key you hold, with per-view exceptions",
    responses=errors(401, 403, 404, 409, 422, 503),
)
async def submit_group_verdict(
    key: str, body: GroupVerdictCreate, state: StateDep, caller: ReviewerCaller
) -> GroupVerdictPublic:
    """``views`` names the views (item ids) that get another verdict or label; naming an
    item of another key is a 422 that names it. Revisions go back through the checks."""
    return await run_in_threadpool(_decide, state, key, body, caller)


def _decide(
    state: ServiceState, key: str, body: GroupVerdictCreate, caller: Caller
) -> GroupVerdictPublic:
    exceptions = [ViewVerdict(view.item_id, verdict_input(view)) for view in body.views]
    with deciding_group(state, key, caller.name, verdict_input(body), exceptions) as outcomes:
        return GroupVerdictPublic(key=key, verdicts=[verdict_public(o) for o in outcomes])
