"""Request ids, JSON logs and Prometheus metrics.

Log lines are JSON objects on stderr with the request id; bodies, photos and API keys are never
logged. With several uvicorn workers, metrics are aggregated through prometheus_client's
multiprocess mode (``PROMETHEUS_MULTIPROC_DIR``, set by ``scanhd serve``).
"""

from __future__ import annotations

import json
import logging
import os
import time
import uuid
from collections.abc import Callable, Iterable
from contextvars import ContextVar
from typing import Any

from prometheus_client import (
    CONTENT_TYPE_LATEST,
    REGISTRY,
    CollectorRegistry,
    Counter,
    Histogram,
    generate_latest,
)
from prometheus_client.core import GaugeMetricFamily
from prometheus_client.multiprocess import MultiProcessCollector
from prometheus_client.registry import Collector
from starlette.requests import ClientDisconnect
from starlette.types import ASGIApp, Message, Receive, Scope, Send

request_id_var: ContextVar[str | None] = ContextVar("request_id", default=None)
access_logger = logging.getLogger("scanhd.access")

REQUESTS = Counter(
    "scanhd_http_requests_total", "HTTP requests answered", ["route", "method", "status"]
)
LATENCY = Histogram(
    "scanhd_http_request_duration_seconds",
    "Time to answer an HTTP request",
    ["route", "method"],
    buckets=(0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0),
)
RECOMMENDATIONS = Counter(
    "scanhd_recommendations_total", "Recommendations answered", ["model_version"]
)
LIVE_ANSWERS_NOT_QUEUED = Counter(
    "scanhd_live_answers_not_queued_total",
    "Flagged live answers kept out of the review queue, by reason (budget, duplicate)",
    ["reason"],
)
METRICS_CONTENT_TYPE = CONTENT_TYPE_LATEST
CLIENT_GONE_STATUS = 499
"""Status counted and logged for a client that went away before its answer (nginx's code)."""


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        line: dict[str, Any] = {
            "time": self.formatTime(record, "%Y-%m-%dT%H:%M:%S%z"),
            "level": record.levelname.lower(),
            "logger": record.name,
            "message": record.getMessage(),
        }
        request_id = request_id_var.get()
        if request_id is not None:
            line["request_id"] = request_id
        line.update(getattr(record, "fields", {}))
        if record.exc_info:
            line["exception"] = self.formatException(record.exc_info)
        return json.dumps(line, default=str)


def configure_logging(level: str) -> None:
    handler = logging.StreamHandler()
    handler.setFormatter(JsonFormatter())
    root = logging.getLogger("scanhd")
    root.handlers[:] = [handler]
    root.setLevel(level.upper())
    root.propagate = False


class ObservabilityMiddleware:
    """Give each request an id (``X-Request-ID``), time it, count it and log one line.

    A client that disconnects before its body is complete (or before its answer) is nothing
    the service did wrong: it is counted and logged as 499 at INFO, not as a 500 traceback.
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        incoming = dict(scope["headers"]).get(b"x-request-id", b"").decode("latin-1")
        request_id = incoming[:64] if incoming.isprintable() and incoming else uuid.uuid4().hex
        token = request_id_var.set(request_id)
        started = time.perf_counter()
        status = 500
        body_complete = False
        client_gone = False

        async def receive_watching() -> Message:
            nonlocal body_complete, client_gone
            message = await receive()
            if message["type"] == "http.request":
                body_complete = not message.get("more_body", False)
            elif message["type"] == "http.disconnect" and not body_complete:
                client_gone = True
            return message

        async def send_with_id(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
                message.setdefault("headers", [])
                message["headers"] = [*message["headers"], (b"x-request-id", request_id.encode())]
            await send(message)

        try:
            await self.app(scope, receive_watching, send_with_id)
        except ClientDisconnect:
            client_gone = True  # nobody is left to answer; the line below says so
        finally:
            elapsed = time.perf_counter() - started
            if client_gone:
                status = CLIENT_GONE_STATUS
            route = getattr(scope.get("route"), "path", None) or "unmatched"
            method = scope["method"]
            REQUESTS.labels(route, method, str(status)).inc()
            LATENCY.labels(route, method).observe(elapsed)
            state = scope.get("state") or {}
            access_logger.info(
                "client disconnected" if client_gone else "request",
                extra={
                    "fields": {
                        "method": method,
                        "route": route,
                        "status": status,
                        "duration_ms": round(elapsed * 1000, 2),
                        "caller": state.get("caller"),
                    }
                },
            )
            request_id_var.reset(token)


class QueueDepthCollector(Collector):
    """Review-queue depth, read from the database at scrape time (shared by all workers)."""

    def __init__(self, depth: Callable[[], dict[str, int]]) -> None:
        self._depth = depth

    def collect(self) -> Iterable[GaugeMetricFamily]:
        family = GaugeMetricFamily(
            "scanhd_review_queue_depth", "Review items not yet decided", labels=["status"]
        )
        for status, count in sorted(self._depth().items()):
            family.add_metric([status], count)
        yield family


def render_metrics(depth: Callable[[], dict[str, int]]) -> bytes:
    """The Prometheus exposition of this process (or all workers) plus the queue depth."""
    if os.environ.get("PROMETHEUS_MULTIPROC_DIR"):
        registry = CollectorRegistry()
        MultiProcessCollector(registry)  # type: ignore[no-untyped-call]
        process = generate_latest(registry)
    else:
        process = generate_latest(REGISTRY)
    queue = CollectorRegistry()
    queue.register(QueueDepthCollector(depth))
    return process + generate_latest(queue)
