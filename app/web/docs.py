"""``/docs``: Swagger UI over the OpenAPI document, its script and stylesheet served from the
installed ``swagger-ui-bundle`` package, so the page works on a network without internet."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse
from swagger_ui_bundle import swagger_ui_path

from app.middleware.security_headers import DOCS_PATH
from flywheel.errors import NotFoundError

STATIC = Path(__file__).resolve().parent / "static"
SWAGGER_UI = Path(str(swagger_ui_path))
ASSETS = {
    "swagger-ui-bundle.js": SWAGGER_UI / "swagger-ui-bundle.js",
    "swagger-ui.css": SWAGGER_UI / "swagger-ui.css",
    "favicon-32x32.png": SWAGGER_UI / "favicon-32x32.png",
    "docs.js": STATIC / "docs.js",
}

router = APIRouter(prefix=DOCS_PATH, include_in_schema=False)


@router.get("")
def docs_page() -> FileResponse:
    return FileResponse(STATIC / "docs.html", media_type="text/html")


@router.get("/assets/{name}")
def docs_asset(name: str) -> FileResponse:
    path = ASSETS.get(name)
    if path is None:
        raise NotFoundError("docs asset", name)
    return FileResponse(path, headers={"Cache-Control": "public, max-age=86400"})
