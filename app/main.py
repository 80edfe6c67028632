"""The FastAPI application, built by :func:`create_app` (uvicorn runs it as a factory)."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import Depends, FastAPI
from fastapi.concurrency import run_in_threadpool
from starlette.types import ASGIApp
from threadpoolctl import threadpool_limits

from app.cors import PhotoCORSMiddleware
from app.errors import install_error_handlers
from app.flywheel_runtime import FlywheelRuntime
from app.limits import BodyLimitMiddleware
from app.live_reviews import LiveReviewTriage
from app.load_shedding import LoadSheddingMiddleware
from app.observability import ObservabilityMiddleware, configure_logging
from app.process_state import build_process_state
from app.recommending import Recommending
from app.registry import ModelRegistry
from app.routers import docs, feedback, models, ops, recommend, recommendations, review, samples
from app.routers.review_page import router as review_page_router
from app.security_headers import SecurityHeadersMiddleware
from app.settings import Settings, get_settings
from app.state import ServiceState
from app.storable import storable_request
from flywheel.review.store_checks import StoreChecker
from scanhd.allocator import return_large_blocks

logger = logging.getLogger("scanhd.service")

DESCRIPTION = """Task-aware laser-profiler configuration. Cell controllers POST a pre-scan photo and
an instruction to `/v1/recommend` and get the five scanner parameters with per-level scores;
they report what was used and how the scan came out to `/v1/feedback`. Every route but the
health checks needs an API key in the `X-API-Key` header."""


def build_state(settings: Settings) -> ServiceState:
    """Connect, check the schema, load the encoder and the active model (if any)."""
    base = build_process_state(settings)
    sessions, encoder, profile, photos, outage = (
        base.sessions,
        base.encoder,
        base.profile,
        base.photos,
        base.outage,
    )
    registry = ModelRegistry(sessions, encoder.fingerprint(), profile, outage)
    registry.sync()
    recommending = Recommending(
        sessions,
        registry,
        encoder,
        photos,
        max_image_bytes=settings.max_image_bytes,
        max_image_pixels=settings.max_image_pixels,
        text_cache_size=settings.text_cache_size,
    )
    checker = StoreChecker(sessions, encoder, profile, photos)
    flywheel = FlywheelRuntime(
        sessions, encoder, profile, photos, registry, settings, checker, outage
    )
    return ServiceState(
        settings,
        base.engine,
        sessions,
        profile,
        encoder,
        photos,
        registry,
        recommending,
        flywheel,
        outage,
        LiveReviewTriage(
            sessions,
            settings.review_live_per_hour,
            settings.review_live_poll_seconds,
            outage,
        ),
    )


class ScanHDApp(FastAPI):
    """FastAPI with the security headers outside Starlette's own error middleware, so that
    even the answer to an unexpected error carries them."""

    def build_middleware_stack(self) -> ASGIApp:
        return SecurityHeadersMiddleware(super().build_middleware_stack())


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
        state = await run_in_threadpool(build_state, settings)
        app.state.scanhd = state
        state.registry.follow(settings.model_poll_seconds)
        state.flywheel.start()
        state.live_reviews.start()
        logger.info("serving", extra={"fields": {"model_loaded": state.registry.loaded}})
        try:
            yield
        finally:
            state.live_reviews.stop()
            state.flywheel.stop()
            state.registry.stop()
            state.engine.dispose()
            blas.restore_original_limits()

    app = ScanHDApp(
        title="ScanHD",
        version="1",
        description=DESCRIPTION,
        lifespan=lifespan,
        dependencies=[Depends(storable_request)],
        docs_url=None,  # served by app.routers.docs from the installed package, not a CDN
        redoc_url=None,
    )
    install_error_handlers(app)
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
