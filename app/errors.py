"""The one place where domain errors become HTTP statuses and JSON error bodies.

Every error answer has the shape ``{"error": {"code": ..., "message": ..., "field": ...}}``.
Domain code raises :mod:`scanhd.errors` / :mod:`flywheel.errors` exceptions without knowing
about HTTP; this module decides the status.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import OperationalError
from starlette.exceptions import HTTPException

from app.deps import get_state
from flywheel.errors import (
    AuthenticationError,
    ConflictError,
    DatabaseNotReadyError,
    InvalidInputError,
    ModelUnavailableError,
    NotFoundError,
    PermissionDeniedError,
    PhotoMissingError,
    StorageFullError,
)
from scanhd.errors import (
    ArtifactError,
    ImageError,
    InstructionError,
    InvalidConfigurationError,
    ScanHDError,
)

logger = logging.getLogger("scanhd.http")


class RequestTooLargeError(ScanHDError):
    """The request body is larger than the configured limit."""


class RequestTimeoutError(ScanHDError):
    """The client stopped sending the request body before it was complete."""


class UnsupportedMediaTypeError(ScanHDError):
    """A request body of a content type the route does not take."""


class OverloadedError(ScanHDError):
    """The worker already answers as many requests as it takes at once."""


class InvalidRequestError(ScanHDError):
    """A request that is well-formed HTTP but breaks the route's contract."""

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


IMAGE_ERRORS = {
    "too_large": (413, "image_too_large"),
    "too_many_pixels": (413, "image_too_many_pixels"),
    "unsupported_format": (415, "unsupported_image_format"),
}

DOMAIN_ERRORS: tuple[tuple[type[Exception], int, str], ...] = (
    (AuthenticationError, 401, "unauthorized"),
    (PermissionDeniedError, 403, "forbidden"),
    (NotFoundError, 404, "not_found"),
    (PhotoMissingError, 404, "photo_missing"),
    (ConflictError, 409, "conflict"),
    (ArtifactError, 409, "model_rejected"),
    (RequestTimeoutError, 408, "request_timeout"),
    (RequestTooLargeError, 413, "request_too_large"),
    (UnsupportedMediaTypeError, 415, "unsupported_media_type"),
    (InstructionError, 422, "invalid_instruction"),
    (InvalidConfigurationError, 422, "invalid_parameters"),
    (InvalidRequestError, 422, "invalid_request"),
    (InvalidInputError, 422, "invalid_request"),
    (DatabaseNotReadyError, 503, "database_unavailable"),
    (ModelUnavailableError, 503, "model_unavailable"),
    (OverloadedError, 503, "overloaded"),
    (StorageFullError, 507, "insufficient_storage"),
)


def error_body(code: str, message: str, field: str | None = None) -> dict[str, Any]:
    error: dict[str, Any] = {"code": code, "message": message}
    if field is not None:
        error["field"] = field
    return {"error": error}


def status_of(exc: Exception) -> tuple[int, str]:
    """HTTP status and error code of a domain error (500 for anything unexpected)."""
    if isinstance(exc, ImageError):
        return IMAGE_ERRORS.get(exc.reason, (422, "image_not_decodable"))
    for kind, status, code in DOMAIN_ERRORS:
        if isinstance(exc, kind):
            return status, code
    return 500, "internal_error"


def install_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(ScanHDError, _domain_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(HTTPException, _http_error)
    app.add_exception_handler(OperationalError, _database_error)


async def _domain_error(request: Request, exc: Exception) -> JSONResponse:
    status, code = status_of(exc)
    field = getattr(exc, "field", None)
    headers = {"WWW-Authenticate": "APIKey"} if status == 401 else None
    if status == 408:
        headers = {"Connection": "close"}  # the rest of the stalled body is never read
    if status >= 500:
        logger.warning("request failed: %s", exc)
    return JSONResponse(error_body(code, str(exc), field), status_code=status, headers=headers)


async def _validation_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    problems = []
    first_field = None
    for error in exc.errors():
        location = [str(part) for part in error.get("loc", ()) if part not in ("body", "query")]
        field = ".".join(location) or None
        first_field = first_field or field
        problems.append(f"{field or 'body'}: {error.get('msg', 'invalid')}")
    body = error_body("validation_error", "; ".join(problems) or "invalid request", first_field)
    return JSONResponse(body, status_code=422)


async def _http_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, HTTPException)
    if isinstance(exc.__cause__, ScanHDError):
        # FastAPI turns whatever fails while it reads a body into a 400; the domain error
        # under it (a body over the limit or one that stalled) says what was wrong.
        return await _domain_error(request, exc.__cause__)
    code = {404: "not_found", 405: "method_not_allowed"}.get(exc.status_code, "http_error")
    return JSONResponse(
        error_body(code, str(exc.detail)), status_code=exc.status_code, headers=exc.headers
    )


async def _database_error(request: Request, exc: Exception) -> JSONResponse:
    # Logged once per outage by the worker's OutageLog, not once per failed request.
    get_state(request).outage.failed("request", exc)
    body = error_body("database_unavailable", "the database is unavailable; retry shortly")
    return JSONResponse(body, status_code=503, headers={"Retry-After": "1"})
