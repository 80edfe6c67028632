"""The framework floor of the service benchmark: a bare FastAPI endpoint taking the same upload.

``uvicorn benchmarks.floor:create_app --factory --workers N`` serves ``POST /v1/recommend``,
which parses the multipart form, reads the photo and answers a small JSON object: the HTTP
server, FastAPI and the form parser, and nothing of ScanHD. The service's throughput is quoted
as a share of this one's, measured in the same run with the same client and workers.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from starlette.datastructures import UploadFile


def create_app() -> FastAPI:
    app = FastAPI()

    @app.post("/v1/recommend")
    async def recommend(request: Request) -> JSONResponse:
        form = await request.form(max_files=1, max_fields=4)
        image = form.get("image")
        if not isinstance(image, UploadFile):
            return JSONResponse({"error": {"code": "invalid_request"}}, status_code=422)
        photo = await image.read()
        return JSONResponse({"bytes": len(photo), "review_recommended": False})

    return app
