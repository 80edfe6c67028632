"""``/docs`` loads everything it needs from the service itself, nothing from a CDN."""

import re

from tests.app.service.conftest import Service
from tests.app.service.errors import assert_error

REFERENCE = re.compile(r'\b(?:src|href|data-openapi-url)="([^"]*)"')
CONTENT_TYPES = {
    ".js": "text/javascript",
    ".css": "text/css",
    ".png": "image/png",
    ".json": "application/json",
}


def test_the_docs_page_and_every_asset_it_references_come_from_the_app(
    sqlite_service: Service,
) -> None:
    client = sqlite_service.client
    page = client.get("/docs")
    assert page.status_code == 200
    assert page.headers["content-type"].startswith("text/html")
    references = REFERENCE.findall(page.text)
    assert len(references) == 5, references  # stylesheet, icon, two scripts, the document
    for url in references:
        assert url.startswith("/") and not url.startswith("//"), url
        asset = client.get(url)
        assert asset.status_code == 200, url
        extension = url[url.rindex(".") :]
        assert asset.headers["content-type"].startswith(CONTENT_TYPES[extension]), url
    bundle = client.get("/docs/assets/swagger-ui-bundle.js").text
    assert "SwaggerUIBundle" in bundle
    assert "SwaggerUIBundle(" in client.get("/docs/assets/docs.js").text


def test_redoc_is_not_served_and_unknown_assets_are_not_found(sqlite_service: Service) -> None:
    client = sqlite_service.client
    assert_error(client.get("/redoc"), 404, "not_found")
    assert_error(client.get("/docs/assets/index.html"), 404, "not_found")
    assert_error(client.get("/docs/assets/..%2F..%2Fsettings.py"), 404, "not_found")
