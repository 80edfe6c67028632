"""FastAPI dependencies: the worker state, database sessions and the caller's role.

FastAPI runs a plain ``def`` dependency in its thread pool, one hop per dependency; under load
each hop waited for the interpreter lock behind the requests' own work, so the cheap ones here
are ``async`` and the key check makes a single hop with its own short session.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable, Iterator
from typing import Annotated

from fastapi import Depends, Request, Security
from fastapi.concurrency import run_in_threadpool
from fastapi.security import APIKeyHeader
from sqlalchemy.orm import Session

from app.state import ServiceState
from flywheel.store.keys import Caller, authenticate, require_role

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


def role(*roles: str) -> Callable[[Caller], Awaitable[Caller]]:
    """A dependency that admits callers with one of ``roles`` (admins always)."""

    async def check(caller: Annotated[Caller, Depends(get_caller)]) -> Caller:
        return require_role(caller, *roles)

    return check


CellCaller = Annotated[Caller, Depends(role("cell"))]
ReviewerCaller = Annotated[Caller, Depends(role("reviewer"))]
ReaderCaller = Annotated[Caller, Depends(role("cell", "reviewer"))]
AdminCaller = Annotated[Caller, Depends(role("admin"))]
