"""OpenAPI descriptions of the error answers routes share."""

from __future__ import annotations

from typing import Any

from app.schemas import ErrorPublic


def errors(*statuses: int) -> dict[int | str, dict[str, Any]]:
    descriptions = {
        401: "No API key, or an unknown or revoked one.",
        403: "The key's role may not do this.",
        404: "No such record.",
        409: "Conflicts with the current state.",
        413: "The upload is over the size or pixel limit.",
        415: "Not an accepted content type or image format.",
        422: "The request breaks the contract; the message and field say how.",
        503: "No model is loaded or the database is unavailable; retry shortly.",
    }
    return {
        status: {"model": ErrorPublic, "description": descriptions[status]} for status in statuses
    }
