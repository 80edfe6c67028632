"""The review page at ``/review``: server-rendered HTML over the same queue and verdict functions
as the JSON review API, signed in with an API key once and then by a server-side session."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Coroutine, Mapping
from functools import partial
from pathlib import Path
from typing import Annotated, Any
from urllib.parse import quote, urlencode

from fastapi import APIRouter, Depends, Form, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, RedirectResponse, Response
from fastapi.routing import APIRoute
from fastapi.templating import Jinja2Templates
from sqlalchemy.orm import Session

from app.deps import SessionDep, StateDep
from app.errors import status_of
from app.photo_response import photo_response
from app.reviewing import accepting, deciding, deciding_group
from app.state import ServiceState
from app.storable import storable_form
from app.web.review_session import (
    SignInRequired,
    end_session,
    forget_session,
    keep_session,
    page_caller,
    sign_in,
    start_session,
)
from app.web.review_view import (
    PARAMETER_FIELD,
    VIEW_FIELD,
    group_verdict_from_form,
    group_view,
    item_view,
    verdict_from_form,
)
from flywheel.errors import AuthenticationError, PermissionDeniedError
from flywheel.review import groups, queue
from flywheel.store.database import transaction
from flywheel.store.keys import Caller
from flywheel.store.models import Sample, Verdict
from flywheel.store.review_items import (
    get_item,
    item_rows,
    items_rows,
    last_group_decisions,
    last_verdict,
)
from flywheel.store.vocabulary import FeedbackCriterion
from scanhd.errors import ScanHDError

PACKAGE = Path(__file__).resolve().parent
templates = Jinja2Templates(directory=PACKAGE / "templates")
templates.env.globals.update(
    criteria=tuple(FeedbackCriterion), parameter_field=PARAMETER_FIELD, view_field=VIEW_FIELD
)


class PageRoute(APIRoute):
    """Pages answer with HTML: no valid cookie redirects to sign-in, a domain error is a page."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handle = super().get_route_handler()

        async def handle_page(request: Request) -> Response:
            try:
                return await handle(request)
            except SignInRequired:
                response = RedirectResponse("/review/sign-in", status_code=303)
                forget_session(response)
                return response
            except ScanHDError as exc:
                status, _ = status_of(exc)
                if status >= 500:
                    raise
                return page(request, "error.html", {"message": str(exc)}, status)

        return handle_page


router = APIRouter(
    prefix="/review",
    tags=["review page"],
    include_in_schema=False,
    route_class=PageRoute,
    dependencies=[Depends(storable_form)],  # the page's forms reach the database unmodelled
)


def page(request: Request, name: str, context: dict[str, Any], status_code: int = 200) -> Response:
    caller = getattr(request.state, "caller", None)
    return templates.TemplateResponse(
        request, name, {"reviewer": caller, **context}, status_code=status_code
    )


def see_other(url: str) -> RedirectResponse:
    return RedirectResponse(url, status_code=303)


PageCaller = Annotated[Caller, Depends(page_caller)]


@router.get("/review.css")
def stylesheet() -> FileResponse:
    return FileResponse(PACKAGE / "static" / "review.css", media_type="text/css")


@router.get("/sign-in")
def sign_in_form(request: Request) -> Response:
    return page(request, "sign_in.html", {})


@router.post("/sign-in")
def submit_sign_in(
    request: Request, state: StateDep, api_key: Annotated[str, Form()] = ""
) -> Response:
    lifetime = state.settings.review_session()
    try:
        with transaction(state.sessions) as session:
            caller = sign_in(session, api_key)
            token = start_session(session, request, caller, lifetime)
    except (AuthenticationError, PermissionDeniedError) as exc:
        status, _ = status_of(exc)
        return page(request, "sign_in.html", {"error": str(exc)}, status)
    request.state.caller = caller.name
    response = see_other("/review")
    keep_session(response, request, token, lifetime)
    return response


@router.post("/sign-out")
def sign_out(request: Request, state: StateDep) -> Response:
    with transaction(state.sessions) as session:
        end_session(session, request)
    response = see_other("/review/sign-in")
    forget_session(response)
    return response


FILTER_FIELDS = ("source", "criterion", "object_id", "cell_id")
"""The queue's filters, as query parameters of the queue and fields of its bulk accept form."""


def queue_filter(fields: Mapping[str, str]) -> groups.QueueFilter:
    """The filter the fields set; an empty field (a form's "any") sets nothing."""
    values = {name: (fields.get(name) or "").strip() or None for name in FILTER_FIELDS}
    return groups.QueueFilter(**values)


@router.get("")
def queue_page(
    request: Request,
    session: SessionDep,
    caller: PageCaller,
    sort: str = "priority",
    decided: str | None = None,
    decided_key: str | None = None,
    accepted: int | None = None,
) -> Response:
    """Keys waiting for a reviewer, each once; a key of one view opens its item page."""
    selection = queue_filter(request.query_params)
    listing = groups.list_groups(session, selection, sort=sort, limit=200)
    shown = [*listing.groups, *groups.claimed_groups(session)]
    # Every row's first view in one batch, not a query per row.
    rows = list(zip(shown, items_rows(session, [group.items[0] for group in shown]), strict=True))
    waiting = len(listing.groups)
    return page(
        request,
        "queue.html",
        {
            "waiting": rows[:waiting],
            "count": listing.count,
            "claimed": rows[waiting:],
            "selection": selection,
            "sort": sort,
            "sorts": groups.SORTS,
            "sources": tuple(queue.PRIORITY),
            "decided": _last_verdict(session, decided),
            "decided_key": _last_group_verdicts(session, decided_key),
            "accepted": accepted,
        },
    )


@router.post("/accept")
async def accept_selection(request: Request, state: StateDep, caller: PageCaller) -> Response:
    """Accept every claimable key the queue's filters select (the queue's bulk accept form)."""
    form = {name: value for name, value in (await request.form()).items() if isinstance(value, str)}
    selection = queue_filter(form)
    outcome = await run_in_threadpool(accepting, state, selection, caller.name)
    shown = {name: getattr(selection, name) for name in FILTER_FIELDS if getattr(selection, name)}
    return see_other(f"/review?{urlencode({**shown, 'accepted': sum(outcome.accepted.values())})}")


@router.get("/groups/{key}")
def group_page(request: Request, state: StateDep, key: str, caller: PageCaller) -> Response:
    return render_group(request, state, key, caller)


@router.post("/groups/{key}/claim")
def claim_group(request: Request, state: StateDep, key: str, caller: PageCaller) -> Response:
    def claim() -> None:
        with transaction(state.sessions) as session:
            groups.claim_group(session, key, caller.name, state.settings.review_lease())

    refused = partial(render_group, request, state, key, caller)
    return act(claim, f"/review/groups/{quote(key, safe='')}", refused)


@router.post("/groups/{key}/release")
def release_group(request: Request, state: StateDep, key: str, caller: PageCaller) -> Response:
    def release() -> None:
        with transaction(state.sessions) as session:
            groups.release_group(session, key, caller.name)

    return act(release, "/review", partial(render_group, request, state, key, caller))


@router.post("/groups/{key}/verdict")
async def submit_group_verdict(
    request: Request, state: StateDep, key: str, caller: PageCaller
) -> Response:
    form = {name: value for name, value in (await request.form()).items() if isinstance(value, str)}

    def decide() -> None:
        with state.sessions() as session:
            view = group_view(session, groups.get_group(session, key), state.profile, caller)
        verdict, exceptions = group_verdict_from_form(form, view, state.profile)
        with deciding_group(state, key, caller.name, verdict, exceptions):
            pass

    then = f"/review?{urlencode({'decided_key': key})}"
    refused = partial(render_group, request, state, key, caller)
    return await run_in_threadpool(act, decide, then, refused)


@router.get("/items/{item_id}")
def item_page(request: Request, state: StateDep, item_id: str, caller: PageCaller) -> Response:
    return render_item(request, state, item_id, caller)


@router.get("/items/{item_id}/photo")
def item_photo(state: StateDep, session: SessionDep, item_id: str, caller: PageCaller) -> Response:
    rows = item_rows(session, get_item(session, item_id))
    subject = rows.subject
    return photo_response(state.photos.open(session, subject.photo_sha256, sample_id=subject.id))


@router.post("/items/{item_id}/claim")
def claim_item(request: Request, state: StateDep, item_id: str, caller: PageCaller) -> Response:
    def claim() -> None:
        with transaction(state.sessions) as session:
            queue.claim(session, item_id, caller.name, state.settings.review_lease())

    refused = partial(render_item, request, state, item_id, caller)
    return act(claim, f"/review/items/{item_id}", refused)


@router.post("/items/{item_id}/release")
def release_item(request: Request, state: StateDep, item_id: str, caller: PageCaller) -> Response:
    def release() -> None:
        with transaction(state.sessions) as session:
            queue.release(session, item_id, caller.name)

    return act(release, "/review", partial(render_item, request, state, item_id, caller))


@router.post("/items/{item_id}/verdict")
async def submit_verdict(
    request: Request, state: StateDep, item_id: str, caller: PageCaller
) -> Response:
    form = {name: value for name, value in (await request.form()).items() if isinstance(value, str)}

    def decide() -> None:
        with state.sessions() as session:
            rows = item_rows(session, get_item(session, item_id))
        with deciding(state, item_id, caller.name, verdict_from_form(form, rows, state.profile)):
            pass

    then = f"/review?decided={item_id}"
    refused = partial(render_item, request, state, item_id, caller)
    return await run_in_threadpool(act, decide, then, refused)


def act(action: Callable[[], None], then: str, refused: Callable[[str, int], Response]) -> Response:
    """Run an action and redirect to ``then``; a refusal shows the item or key with the reason
    (``refused(reason, status)``)."""
    try:
        action()
    except ScanHDError as exc:
        status, _ = status_of(exc)
        if status >= 500 or status == 404:
            raise
        return refused(str(exc), status)
    return see_other(then)


def render_item(
    request: Request,
    state: ServiceState,
    item_id: str,
    caller: Caller,
    error: str | None = None,
    status_code: int = 200,
) -> Response:
    with state.sessions() as session:
        view = item_view(item_rows(session, get_item(session, item_id)), state.profile, caller)
        return page(request, "item.html", {"view": view, "error": error}, status_code)


def render_group(
    request: Request,
    state: ServiceState,
    key: str,
    caller: Caller,
    error: str | None = None,
    status_code: int = 200,
) -> Response:
    with state.sessions() as session:
        view = group_view(session, groups.get_group(session, key), state.profile, caller)
        return page(request, "group.html", {"view": view, "error": error}, status_code)


def _last_group_verdicts(session: Session, key: str | None) -> tuple[str, Counter[str]] | None:
    """How many views of ``key`` the verdict just given decided each way, for the notice."""
    if key is None:
        return None
    decisions = last_group_decisions(session, key)
    return (key, Counter(decisions)) if decisions else None


def _last_verdict(session: Session, item_id: str | None) -> tuple[Verdict, Sample | None] | None:
    """The verdict just given on ``item_id`` and the sample it left, for the queue's notice."""
    return last_verdict(session, item_id) if item_id is not None else None
