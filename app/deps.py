"""FastAPI dependencies: the worker state, database sessions and the caller's role.

FastAPI runs a plain ``def`` dependency in its thread pool, one hop per dependency; under load
each hop waited for the interpreter lock behind the requests' own work, so the cheap ones here
are ``async`` and the key check makes a single hop with its own short session.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable, Iterator
from typing import Annotated

from fastapi import Depends, Query, Request, Security
from fastapi.concurrency import run_in_threadpool
from fastapi.security import APIKeyHeader
from sqlalchemy.orm import Session

from app.state import ServiceState
from flywheel.errors import PermissionDeniedError
from flywheel.store.keys import Caller, authenticate, require_role
from flywheel.store.photo_links import PhotoSigner
from flywheel.store.vocabulary import Role

api_key_header = APIKeyHeader(
    name="X-API-Key", auto_error=False, description="An API key from `scanhd keys create`."
)


def get_state(request: Request) -> ServiceState:
    state: ServiceState = request.app.state.scanhd
    return state


async def request_state(request: Request) -> ServiceState:
    """:func:`get_state` as a dependency, on the event loop."""
    return get_state(request)


StateDep = Annotated[ServiceState, Depends(request_state)]


def get_session(state: StateDep) -> Iterator[Session]:
    with state.sessions() as session:
        yield session


SessionDep = Annotated[Session, Depends(get_session)]


async def get_caller(
    request: Request,
    state: StateDep,
    api_key: Annotated[str | None, Security(api_key_header)],
) -> Caller:
    caller = await run_in_threadpool(_authenticate, state, api_key)
    request.state.caller = caller.name
    return caller


def _authenticate(state: ServiceState, api_key: str | None) -> Caller:
    # A session of its own, closed before the route runs: a recommend opens another to store,
    # and holding two connections per request ran the pool dry at concurrency 32.
    with state.sessions() as session:
        return authenticate(session, api_key)


def role(*roles: Role) -> Callable[[Caller], Awaitable[Caller]]:
    """A dependency that admits callers with one of ``roles`` (admins always)."""

    async def check(caller: Annotated[Caller, Depends(get_caller)]) -> Caller:
        return require_role(caller, *roles)

    return check


SIGNED_LINK_CALLER = "signed photo link"


async def photo_reader(
    request: Request,
    state: StateDep,
    sample_id: str,
    api_key: Annotated[str | None, Security(api_key_header)],
    expires: Annotated[
        int | None, Query(description="Expiry (unix seconds) of a signed photo link.")
    ] = None,
    signature: Annotated[
        str | None, Query(max_length=200, description="HMAC of a signed photo link.")
    ] = None,
) -> str:
    """Who reads a photo: a reviewer's API key, or a signed link (from a Label Studio export)
    that a browser can follow without a key; a link's parameters, when present, decide."""
    if expires is None and signature is None:
        caller = require_role(await get_caller(request, state, api_key), Role.REVIEWER)
        return caller.name
    if expires is None or signature is None:
        raise PermissionDeniedError("a photo link needs both 'expires' and 'signature'")
    await run_in_threadpool(_verify_photo_link, state, sample_id, expires, signature)
    request.state.caller = SIGNED_LINK_CALLER
    return SIGNED_LINK_CALLER


def _verify_photo_link(state: ServiceState, sample_id: str, expires: int, signature: str) -> None:
    with state.sessions() as session, session.begin():
        signer = PhotoSigner.for_service(session, state.settings.photo_url_key())
    signer.verify(sample_id, expires, signature)


CellCaller = Annotated[Caller, Depends(role(Role.CELL))]
ReviewerCaller = Annotated[Caller, Depends(role(Role.REVIEWER))]
ReaderCaller = Annotated[Caller, Depends(role(Role.CELL, Role.REVIEWER))]
AdminCaller = Annotated[Caller, Depends(role(Role.ADMIN))]
PhotoReader = Annotated[str, Depends(photo_reader)]
