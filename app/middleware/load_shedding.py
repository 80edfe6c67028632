"""Answer 503 at once when a worker already has its fill of requests, instead of queueing.

A cell controller that waits seconds for its parameters stalls its robot; one told at once to
retry (``Retry-After``) can try another replica or come back when the burst is over. The count
is per worker process (each is one event loop); the health checks and metrics are never shed, so
monitoring sees an overloaded service as alive and ready. A refusal closes its connection, so the
client's retry lands on whichever worker accepts first.
"""

from __future__ import annotations

import json

from starlette.types import ASGIApp, Receive, Scope, Send

from app.errors import OverloadedError, error_body, status_of

EXEMPT_PATHS = frozenset({"/healthz", "/readyz", "/metrics"})
RETRY_AFTER_S = 1


class LoadSheddingMiddleware:
    def __init__(self, app: ASGIApp, max_inflight: int) -> None:
        self.app = app
        self.max_inflight = max_inflight
        self.inflight = 0

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["path"] in EXEMPT_PATHS:
            await self.app(scope, receive, send)
            return
        if self.inflight >= self.max_inflight:
            await _shed(send, self.max_inflight)
            return
        self.inflight += 1  # one event loop per worker: no lock needed between await points
        try:
            await self.app(scope, receive, send)
        finally:
            self.inflight -= 1


async def _shed(send: Send, limit: int) -> None:
    error = OverloadedError(f"this worker is already answering {limit} requests; retry shortly")
    status, code = status_of(error)
    body = json.dumps(error_body(code, str(error))).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                (b"retry-after", str(RETRY_AFTER_S).encode()),
                # The client's next connection is accepted by whichever worker gets to it first,
                # the least busy one: uvicorn's workers share a socket, and keep-alive
                # connections otherwise stay where they were first accepted (7 of 8 on one).
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})
