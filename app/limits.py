"""Refuse oversized request bodies before they are buffered.

A declared ``Content-Length`` over the limit is answered with 413 without reading the body; a
body without one (chunked) is counted as it streams and cut off at the limit.
"""

from __future__ import annotations

import json

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.errors import RequestTooLargeError, error_body

FORM_OVERHEAD_BYTES = 64 * 1024
"""Room for multipart boundaries and the text fields beside the photo."""


def body_limit(max_image_bytes: int, content_type: str) -> int:
    """Largest body that can carry a photo of ``max_image_bytes`` in this content type."""
    if content_type.startswith("application/json"):
        return max_image_bytes * 4 // 3 + 4 + FORM_OVERHEAD_BYTES  # base64 grows by 4/3
    return max_image_bytes + FORM_OVERHEAD_BYTES


class BodyLimitMiddleware:
    def __init__(self, app: ASGIApp, max_image_bytes: int) -> None:
        self.app = app
        self.max_image_bytes = max_image_bytes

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

        async def counted() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise RequestTooLargeError(f"the request body is over {limit} bytes")
            return message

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
