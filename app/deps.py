"""FastAPI dependencies: the worker state, database sessions and the caller's role."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Annotated

from fastapi import Depends, Request, Security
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


StateDep = Annotated[ServiceState, Depends(get_state)]


def get_session(state: StateDep) -> Iterator[Session]:
    with state.sessions() as session:
        yield session


SessionDep = Annotated[Session, Depends(get_session)]


def get_caller(
    request: Request,
    session: SessionDep,
    api_key: Annotated[str | None, Security(api_key_header)],
) -> Caller:
    caller = authenticate(session, api_key)
    # End the read so its connection goes back to the pool while the request works: a
    # recommend opens its own session to store, and holding two connections per request ran
    # the pool dry at concurrency 32 (requests waited out the 30 s pool timeout, then 500).
    session.rollback()
    request.state.caller = caller.name
    return caller


def role(*roles: str) -> Callable[[Caller], Caller]:
    """A dependency that admits callers with one of ``roles`` (admins always)."""

    def check(caller: Annotated[Caller, Depends(get_caller)]) -> Caller:
        return require_role(caller, *roles)

    return check


CellCaller = Annotated[Caller, Depends(role("cell"))]
ReviewerCaller = Annotated[Caller, Depends(role("reviewer"))]
ReaderCaller = Annotated[Caller, Depends(role("cell", "reviewer"))]
AdminCaller = Annotated[Caller, Depends(role("admin"))]
