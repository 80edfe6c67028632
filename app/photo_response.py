"""A stored photo as an HTTP answer, streamed from the photo store a piece at a time."""

from __future__ import annotations

from fastapi.responses import StreamingResponse

from flywheel.store.photos import StoredPhoto

CACHE_CONTROL = "private, max-age=3600"


def photo_response(photo: StoredPhoto) -> StreamingResponse:
    headers = {"Cache-Control": CACHE_CONTROL, "Content-Length": str(photo.size_bytes)}
    return StreamingResponse(photo.chunks, media_type=photo.media_type, headers=headers)
