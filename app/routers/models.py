"""The model registry: versions, and which one serves."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool

from app.deps import AdminCaller, ReaderCaller, SessionDep, StateDep
from app.routers.public import model_version_public
from app.routers.responses import errors
from app.schemas import ModelsPublic, ModelVersionPublic
from app.state import ServiceState
from flywheel.store import versions

router = APIRouter(prefix="/v1/models", tags=["models"])


@router.get(
    "",
    response_model=ModelsPublic,
    summary="Every model version, newest first",
    responses=errors(401, 403, 503),
)
def list_models(session: SessionDep, caller: ReaderCaller) -> ModelsPublic:
    active = versions.active_version(session)
    rows = versions.list_versions(session)
    return ModelsPublic(data=[model_version_public(row, active) for row in rows], count=len(rows))


@router.post(
    "/{version}/activate",
    response_model=ModelVersionPublic,
    summary="Serve this version (also how to roll back)",
    responses=errors(401, 403, 404, 409, 503),
)
async def activate_model(version: str, state: StateDep, caller: AdminCaller) -> ModelVersionPublic:
    """The version is loaded and checked in full (artifact checksums, encoder, sensor profile)
    before it replaces the serving one; a version that fails is refused with 409 and the old
    one keeps serving. Every worker follows within a few seconds."""
    return await run_in_threadpool(_activate, state, version, caller.name)


def _activate(state: ServiceState, version: str, actor: str) -> ModelVersionPublic:
    state.registry.activate(version, actor)
    with state.sessions() as session:
        return model_version_public(versions.get_version(session, version), version)
