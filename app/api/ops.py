"""Liveness, readiness and metrics for the plant's monitoring."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response
from sqlalchemy.exc import SQLAlchemyError

from app.deps import StateDep
from app.error_responses import errors
from app.errors import error_body
from app.middleware.observability import METRICS_CONTENT_TYPE, render_metrics
from app.schemas import Health, Readiness
from app.state import ServiceState
from flywheel.store.database import check_connection
from flywheel.store.review_items import depth_by_status

router = APIRouter(tags=["operations"])


@router.get("/healthz", response_model=Health, summary="The process is alive")
def healthz() -> Health:
    return Health(status="ok")


@router.get(
    "/readyz",
    response_model=Readiness,
    summary="A model is loaded, the database answers and a photo can be stored",
    responses=errors(503),
)
def readyz(state: StateDep) -> Readiness | JSONResponse:
    if not state.registry.loaded:
        return _unready("model_unavailable", "no model version is loaded yet")
    try:
        check_connection(state.engine)
    except SQLAlchemyError as exc:
        return _unready(
            "database_unavailable", f"the database does not answer ({type(exc).__name__})"
        )
    storage_problem = state.photos.storage_problem(reserve_bytes=state.settings.max_image_bytes)
    if storage_problem is not None:
        return _unready("insufficient_storage", storage_problem)
    return Readiness(status="ready", model_version=state.registry.current.version)


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=Response,
    responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}}}},
)
async def metrics(state: StateDep) -> Response:
    body = await run_in_threadpool(render_metrics, lambda: _queue_depth(state))
    return Response(body, media_type=METRICS_CONTENT_TYPE)


def _queue_depth(state: ServiceState) -> dict[str, int]:
    """Review items not yet decided, by status (open or claimed)."""
    try:
        with state.sessions() as session:
            return depth_by_status(session)
    except SQLAlchemyError:
        return {}


def _unready(code: str, message: str) -> JSONResponse:
    return JSONResponse(error_body(code, message), status_code=503, headers={"Retry-After": "1"})
