"""``POST /v1/recommend``: a photo and an instruction in, the scanner parameters out."""

from __future__ import annotations

import base64
import binascii
from typing import Any

from anyio import to_thread
from fastapi import APIRouter, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from starlette.datastructures import UploadFile
from starlette.formparsers import MultiPartException

from app.deps import CellCaller, StateDep
from app.error_responses import errors
from app.errors import InvalidRequestError, UnsupportedMediaTypeError
from app.middleware.observability import RECOMMENDATIONS
from app.openapi import ANSWER_EXAMPLE_REFERENCE
from app.public import recommendation_public
from app.recommending import RecommendInput
from app.schemas import RecommendationPublic, RecommendFields, RecommendJSON

router = APIRouter(prefix="/v1/recommend", tags=["recommend"])

FORM_FIELDS = {"image", "instruction", "cell_id", "client_request_id"}
IMAGE_TYPES = "image/jpeg, image/png, image/bmp, image/tiff"

REQUEST_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["image", "instruction"],
                    "properties": {
                        "image": {"type": "string", "format": "binary"},
                        **RecommendFields.model_json_schema()["properties"],
                    },
                    "additionalProperties": False,
                },
                "encoding": {"image": {"contentType": IMAGE_TYPES}},
            },
            "application/json": {
                "schema": RecommendJSON.model_json_schema(),
                "example": {
                    "image_base64": "/9j/4AAQSkZJRgABAQ...",
                    "instruction": "check the solder joints up close",
                    "cell_id": "cell-07",
                    "client_request_id": "job-1841-part-3",
                },
            },
        },
    }
}


@router.post(
    "",
    response_model=RecommendationPublic,
    summary="Recommend scanner parameters for a photo and an instruction",
    openapi_extra=REQUEST_BODY,
    responses={
        200: {"content": {"application/json": {"examples": {"answer": ANSWER_EXAMPLE_REFERENCE}}}},
        **errors(401, 403, 413, 415, 422, 503),
    },
)
async def recommend(request: Request, caller: CellCaller, state: StateDep) -> JSONResponse:
    """Send the pre-scan photo as ``image`` (multipart) or ``image_base64`` (JSON).

    A repeated ``client_request_id`` from the same key and cell returns the first answer
    instead of recording a second one. The ``Server-Timing`` header breaks the time down into
    decode, encode, inference and storage.
    """
    payload = await _read_request(request)
    answer = await to_thread.run_sync(
        state.recommending.recommend, payload, caller, limiter=state.answer_slots
    )
    if not answer.replayed:
        RECOMMENDATIONS.labels(answer.record.model_version).inc()
    headers = {"Server-Timing": answer.timings.header()} if answer.timings.stages else {}
    if answer.replayed:
        headers["Idempotent-Replayed"] = "true"
    body = recommendation_public(answer.record).model_dump(mode="json")
    return JSONResponse(body, headers=headers)


async def _read_request(request: Request) -> RecommendInput:
    content_type = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if content_type == "multipart/form-data":
        return await _read_form(request)
    if content_type == "application/json":
        return _read_json(await request.body())
    raise UnsupportedMediaTypeError(
        f"content type {content_type or '(none)'} is not accepted; send multipart/form-data "
        "with an image file or application/json with image_base64"
    )


async def _read_form(request: Request) -> RecommendInput:
    try:
        form = await request.form(max_files=1, max_fields=len(FORM_FIELDS))
    except MultiPartException as exc:
        raise InvalidRequestError(f"the multipart form cannot be read: {exc.message}") from exc
    unknown = sorted(set(form.keys()) - FORM_FIELDS)
    if unknown:
        raise InvalidRequestError(f"unknown field {unknown[0]!r}", field=unknown[0])
    image = form.get("image")
    if not isinstance(image, UploadFile):
        raise InvalidRequestError("the photo must be sent as a file named 'image'", field="image")
    texts = {}
    for name in FORM_FIELDS - {"image"}:
        value = form.get(name)
        if isinstance(value, UploadFile):
            raise InvalidRequestError(f"{name} must be a text field, not a file", field=name)
        if value is not None:
            texts[name] = value
    fields = _validate(RecommendFields, texts)
    return RecommendInput(
        await image.read(), fields.instruction, fields.cell_id, fields.client_request_id
    )


def _read_json(body: bytes) -> RecommendInput:
    try:
        payload = RecommendJSON.model_validate_json(body)
    except ValidationError as exc:
        raise RequestValidationError(exc.errors()) from exc
    try:
        image = base64.b64decode(payload.image_base64, validate=True)
    except (binascii.Error, ValueError) as exc:
        raise InvalidRequestError("image_base64 is not valid base64", field="image_base64") from exc
    return RecommendInput(image, payload.instruction, payload.cell_id, payload.client_request_id)


def _validate(model: type[RecommendFields], values: dict[str, Any]) -> RecommendFields:
    try:
        return model.model_validate(values)
    except ValidationError as exc:
        raise RequestValidationError(exc.errors()) from exc
