"""CORS on the photo route only, for the configured Label Studio origins.

Label Studio's page loads a task's photo from this service; the rest of the API is for cells
and scripts, which need no CORS, so no other route answers a browser from another origin.
"""

from __future__ import annotations

import re

from starlette.datastructures import Headers
from starlette.middleware.cors import CORSMiddleware
from starlette.responses import JSONResponse, Response
from starlette.types import ASGIApp, Receive, Scope, Send

from app.errors import error_body

PHOTO_PATH = re.compile(r"^/v1/samples/[^/]+/photo$")
PREFLIGHT_MAX_AGE_S = 600


class JsonRefusalCORSMiddleware(CORSMiddleware):
    """A refused preflight says why in the service's JSON error shape, not in plain text."""

    def preflight_response(self, request_headers: Headers) -> Response:
        response = super().preflight_response(request_headers)
        if response.status_code < 400:
            return response
        headers = {
            name: value
            for name, value in response.headers.items()
            if name not in ("content-length", "content-type")
        }
        body = error_body("cors_refused", bytes(response.body).decode())
        return JSONResponse(body, status_code=response.status_code, headers=headers)


class PhotoCORSMiddleware:
    """Starlette's CORS handling (GET and its preflight) on ``/v1/samples/<id>/photo``."""

    def __init__(self, app: ASGIApp, origins: list[str]) -> None:
        self.app = app
        self.cors = JsonRefusalCORSMiddleware(
            app, allow_origins=origins, allow_methods=["GET"], max_age=PREFLIGHT_MAX_AGE_S
        )

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and PHOTO_PATH.match(scope["path"]):
            await self.cors(scope, receive, send)
        else:
            await self.app(scope, receive, send)
