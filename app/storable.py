"""Text the database cannot store, refused where it enters the service.

PostgreSQL's text holds every character but NUL (the other one neither database takes, a lone
surrogate, is already refused by pydantic and cannot come out of URL or form decoding). Request
bodies are checked by the request models (``app.schemas.Strict``); everything else a client can
put text into (path, query, cookies, form fields) by the dependencies below, before any query.
"""

from __future__ import annotations

from collections.abc import Iterable

from fastapi import Request
from fastapi.exceptions import RequestValidationError

ERROR_TYPE = "unstorable_text"
REFUSAL = "contains a NUL character, which cannot be stored"


def storable(text: str) -> bool:
    return "\x00" not in text


def refuse_unstorable(location: str, fields: Iterable[tuple[str, object]]) -> None:
    """Raise a validation error naming the first field whose text cannot be stored."""
    for name, value in fields:
        if isinstance(value, str) and not storable(value):
            raise RequestValidationError(
                [{"type": ERROR_TYPE, "loc": (location, name), "msg": REFUSAL}]
            )


async def storable_request(request: Request) -> None:
    """App-wide: the path parameters, query parameters and cookies."""
    refuse_unstorable("path", request.path_params.items())
    refuse_unstorable("query", request.query_params.multi_items())
    refuse_unstorable("cookie", request.cookies.items())


async def storable_form(request: Request) -> None:
    """For routes that read a form (urlencoded or multipart): its text fields."""
    refuse_unstorable("body", (await request.form()).multi_items())
