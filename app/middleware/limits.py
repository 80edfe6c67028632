"""Refuse oversized request bodies before they are buffered, and stalled ones.

A declared ``Content-Length`` over the limit is answered with 413 without reading the body; a
body without one (chunked) is counted as it streams and cut off at the limit. A body whose
next piece does not arrive within the timeout (a ``Content-Length`` larger than what is sent)
is answered with 408.
"""

from __future__ import annotations

import json

import anyio
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.errors import RequestTimeoutError, RequestTooLargeError, error_body

FORM_OVERHEAD_BYTES = 64 * 1024
"""Room for multipart boundaries and the text fields beside the photo."""


def body_limit(max_image_bytes: int, content_type: str) -> int:
    """Largest body that can carry a photo of ``max_image_bytes`` in this content type."""
    if content_type.startswith("application/json"):
        return max_image_bytes * 4 // 3 + 4 + FORM_OVERHEAD_BYTES  # base64 grows by 4/3
    return max_image_bytes + FORM_OVERHEAD_BYTES


class BodyLimitMiddleware:
    def __init__(self, app: ASGIApp, max_image_bytes: int, body_timeout_s: float) -> None:
        self.app = app
        self.max_image_bytes = max_image_bytes
        self.body_timeout_s = body_timeout_s

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] not in ("POST", "PUT", "PATCH"):
            await self.app(scope, receive, send)
            return
        headers = dict(scope["headers"])
        limit = body_limit(self.max_image_bytes, headers.get(b"content-type", b"").decode())
        declared = headers.get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            await _refuse(send, f"the request body of {int(declared)} bytes is over {limit}")
            return
        received = 0
        complete = False

        async def counted() -> Message:
            nonlocal received, complete
            if complete:  # afterwards only a disconnect can come, and waiting for it is fine
                return await receive()
            with anyio.move_on_after(self.body_timeout_s):
                message = await receive()
                if message["type"] == "http.request":
                    received += len(message.get("body", b""))
                    if received > limit:
                        raise RequestTooLargeError(f"the request body is over {limit} bytes")
                    complete = not message.get("more_body", False)
                return message
            raise RequestTimeoutError(
                f"no part of the request body arrived for {self.body_timeout_s:g} s after "
                f"{received} bytes"
            )

        await self.app(scope, counted, send)


async def _refuse(send: Send, message: str) -> None:
    body = json.dumps(error_body("request_too_large", message)).encode()
    await send(
        {
            "type": "http.response.start",
            "status": 413,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})
