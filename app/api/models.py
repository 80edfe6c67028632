"""The model registry: versions, and which one serves."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.concurrency import run_in_threadpool

from app.deps import AdminCaller, ReaderCaller, SessionDep, StateDep
from app.error_responses import errors
from app.public import model_version_public, retrain_job_public
from app.schemas import (
    ModelsPublic,
    ModelVersionPublic,
    RetrainCreate,
    RetrainJobPublic,
    RetrainJobsPublic,
)
from app.state import ServiceState
from flywheel.retraining import enqueue
from flywheel.store import retrain_jobs, versions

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


@router.post(
    "/retrain",
    response_model=RetrainJobPublic,
    status_code=202,
    summary="Queue a retrain for the worker (409 while one is queued or running)",
    responses=errors(401, 403, 409, 422, 503),
)
def start_retrain(
    state: StateDep, caller: AdminCaller, body: RetrainCreate | None = None
) -> RetrainJobPublic:
    """Incremental (default): newly canonical samples are added and rejected ones unlearned;
    full: a fresh fit on every canonical sample. The candidate becomes active only if its
    held-out average Exact is not below its parent's by more than the configured tolerance
    plus the noise of the paired comparison (the job report's ``holdout.allowed_drop``). The job
    is ``queued`` until ``scanhd worker`` runs it; its ``status`` tells how it ended."""
    job_id = enqueue(state.sessions, (body or RetrainCreate()).kind, caller.name)
    with state.sessions() as session:
        return retrain_job_public(retrain_jobs.get_job(session, job_id))


@router.get(
    "/retrain",
    response_model=RetrainJobsPublic,
    summary="Retrain jobs, newest first",
    responses=errors(401, 403, 503),
)
def list_retrains(
    session: SessionDep,
    caller: ReaderCaller,
    limit: Annotated[int, Query(ge=1, le=200)] = 20,
) -> RetrainJobsPublic:
    page = retrain_jobs.list_jobs(session, limit=limit)
    return RetrainJobsPublic(data=[retrain_job_public(job) for job in page.jobs], count=page.count)


@router.get(
    "/retrain/{job_id}",
    response_model=RetrainJobPublic,
    summary="One retrain job: status, candidate and its report",
    responses=errors(401, 403, 404, 503),
)
def read_retrain(job_id: str, session: SessionDep, caller: ReaderCaller) -> RetrainJobPublic:
    return retrain_job_public(retrain_jobs.get_job(session, job_id))
