"""The FastAPI application, built by :func:`create_app` (uvicorn runs it as a factory)."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import Any

from anyio import CapacityLimiter
from fastapi import Depends, FastAPI
from fastapi.concurrency import run_in_threadpool
from starlette.types import ASGIApp
from threadpoolctl import threadpool_limits

from app.api import feedback, models, ops, recommend, recommendations, review, samples
from app.api.review_groups import router as review_groups_router
from app.errors import install_error_handlers
from app.following import Follower
from app.middleware.cors import PhotoCORSMiddleware
from app.middleware.limits import BodyLimitMiddleware
from app.middleware.load_shedding import LoadSheddingMiddleware
from app.middleware.observability import ObservabilityMiddleware, configure_logging
from app.middleware.security_headers import SecurityHeadersMiddleware
from app.openapi import profile_document
from app.process_state import build_process_state
from app.recommending import Recommending
from app.registry import ModelRegistry
from app.settings import Settings, get_settings
from app.state import ServiceState
from app.storable import storable_request
from app.web import docs
from app.web.review_page import router as review_page_router
from app.web.review_stats import router as review_stats_router
from flywheel.review.refiner import KnowledgeRefiner
from flywheel.review.store_checks import StoreChecker
from scanhd.allocator import return_large_blocks
from scanhd.profile import SensorProfile

logger = logging.getLogger("scanhd.service")

DESCRIPTION = """Task-aware laser-profiler configuration. Cell controllers POST a pre-scan photo and
an instruction to `/v1/recommend` and get the scanner parameters with per-level scores;
they report what was used and how the scan came out to `/v1/feedback`. Every route but the
health checks needs an API key in the `X-API-Key` header."""


def build_state(settings: Settings, answer_slots: CapacityLimiter) -> ServiceState:
    """Connect, check the schema, load the encoder, the active model and the checks' reference
    (each if any)."""
    base = build_process_state(settings)
    registry = ModelRegistry(base.sessions, base.encoder.fingerprint(), base.profile, base.outage)
    registry.sync()
    checker = StoreChecker(base.sessions, base.encoder, base.profile, base.photos)
    checker.sync()
    recommending = Recommending(
        base.sessions,
        registry,
        base.encoder,
        base.photos,
        max_image_bytes=settings.max_image_bytes,
        max_image_pixels=settings.max_image_pixels,
        text_cache_size=settings.text_cache_size,
    )
    return ServiceState(
        settings,
        base.engine,
        base.sessions,
        base.profile,
        base.encoder,
        base.photos,
        registry,
        recommending,
        checker,
        KnowledgeRefiner(base.profile),
        base.outage,
        answer_slots,
    )


class ScanHDApp(FastAPI):
    """FastAPI with the security headers outside Starlette's own error middleware, so that
    even the answer to an unexpected error carries them, and with an OpenAPI document of the
    configured sensor profile."""

    def __init__(self, sensor_profile: Callable[[], SensorProfile], **options: Any) -> None:
        super().__init__(**options)
        self.sensor_profile = sensor_profile

    def build_middleware_stack(self) -> ASGIApp:
        return SecurityHeadersMiddleware(super().build_middleware_stack())

    def openapi(self) -> dict[str, Any]:
        if self.openapi_schema is None:
            self.openapi_schema = profile_document(super().openapi(), self.sensor_profile())
        return self.openapi_schema


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()
    configure_logging(settings.log_level)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # One BLAS thread per worker: requests already run side by side in threads and worker
        # processes, and OpenBLAS's own threads made a 0.3 ms projection take 20-300 ms when
        # several requests (or other processes) wanted the same cores.
        blas = threadpool_limits(limits=1, user_api="blas")
        return_large_blocks()  # a large photo's memory is given back once it is freed
        answer_slots = CapacityLimiter(settings.answer_threads)  # made on the event loop it serves
        state = await run_in_threadpool(build_state, settings, answer_slots)
        app.state.scanhd = state
        # What scanhd worker promotes and fits reaches this worker through the database, each
        # followed in a thread of its own (app.following).
        state.registry.follow(settings.model_poll_seconds)
        references = Follower(
            "checks reference follower",
            state.checker.sync,
            settings.model_poll_seconds,
            state.engine,
            state.outage,
        )
        references.start()
        logger.info("serving", extra={"fields": {"model_loaded": state.registry.loaded}})
        try:
            yield
        finally:
            references.stop()
            state.registry.stop()
            state.engine.dispose()
            blas.restore_original_limits()

    app = ScanHDApp(
        settings.sensor_profile,
        title="ScanHD",
        version="1",
        description=DESCRIPTION,
        lifespan=lifespan,
        dependencies=[Depends(storable_request)],
        docs_url=None,  # served by app.web.docs from the installed package, not a CDN
        redoc_url=None,
    )
    install_error_handlers(app)
    app.include_router(review_stats_router)  # first: /v1/review/{item_id} would take "stats"
    app.include_router(review_groups_router)  # and "groups"
    for module in (recommend, feedback, recommendations, models, review, samples, ops, docs):
        app.include_router(module.router)
    app.include_router(review_page_router)
    app.add_middleware(
        BodyLimitMiddleware,
        max_image_bytes=settings.max_image_bytes,
        body_timeout_s=settings.body_timeout_s,
    )
    # Inside the request ids, metrics and log lines (a shed request is counted as a 503), outside
    # everything that reads the body.
    app.add_middleware(LoadSheddingMiddleware, max_inflight=settings.max_inflight)
    app.add_middleware(PhotoCORSMiddleware, origins=settings.labelstudio_origin_list())
    app.add_middleware(ObservabilityMiddleware)
    return app
