"""Every answer carries a Content-Security-Policy and the usual browser guards: API answers,
pages, assets, refusals, unmatched paths and an unexpected error alike."""

from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from tests.app.service.conftest import Service

GUARDS = {
    "x-content-type-options": "nosniff",
    "x-frame-options": "DENY",
    "referrer-policy": "no-referrer",
}


def policy(response: Any) -> dict[str, list[str]]:
    """The response's one Content-Security-Policy, by directive."""
    (header,) = response.headers.get_list("content-security-policy")
    directives = [part.split() for part in header.split(";") if part.strip()]
    return {name: sources for name, *sources in directives}


def assert_guarded(response: Any) -> dict[str, list[str]]:
    for name, value in GUARDS.items():
        assert response.headers.get_list(name) == [value], (response.url, name)
    directives = policy(response)
    assert directives["frame-ancestors"] == ["'none'"]
    assert directives["default-src"] == ["'none'"]
    assert not [
        source for sources in directives.values() for source in sources if "unsafe" in source
    ]
    return directives


@pytest.fixture(scope="module")
def failing_client(sqlite_service: Service) -> TestClient:
    """A client that sees the 500 of a route failing unexpectedly instead of the exception."""
    app = sqlite_service.client.app
    assert isinstance(app, FastAPI)

    def fail() -> None:
        raise RuntimeError("an unexpected failure")

    app.add_api_route("/test-only/unexpected-failure", fail)
    return TestClient(app, raise_server_exceptions=False)


def test_every_answer_carries_the_headers(
    sqlite_service: Service, photo: bytes, failing_client: TestClient
) -> None:
    service = sqlite_service
    client = service.client
    cell = service.headers("cell")
    answers = {
        "health": client.get("/healthz"),
        "recommend": service.recommend(photo),
        "no key": client.get("/v1/models"),
        "invalid body": client.post("/v1/feedback", json={"outcome": 3}, headers=cell),
        "too large": client.post(
            "/v1/recommend",
            content=b"\0" * (service.state.settings.max_image_bytes + 128 * 1024),
            headers={**cell, "content-type": "multipart/form-data; boundary=x"},
        ),
        "unmatched": client.get("/no/such/path"),
        "wrong method": client.delete("/healthz"),
        "metrics": client.get("/metrics"),
        "openapi": client.get("/openapi.json"),
        "sign-in page": client.get("/review/sign-in"),
        "redirect to sign-in": client.get("/review", follow_redirects=False),
        "stylesheet": client.get("/review/review.css"),
        "docs": client.get("/docs"),
        "docs asset": client.get("/docs/assets/swagger-ui.css"),
        "unexpected failure": failing_client.get("/test-only/unexpected-failure"),
    }
    statuses = {name: response.status_code for name, response in answers.items()}
    assert statuses == {
        "health": 200,
        "recommend": 200,
        "no key": 401,
        "invalid body": 422,
        "too large": 413,
        "unmatched": 404,
        "wrong method": 405,
        "metrics": 200,
        "openapi": 200,
        "sign-in page": 200,
        "redirect to sign-in": 303,
        "stylesheet": 200,
        "docs": 200,
        "docs asset": 200,
        "unexpected failure": 500,
    }
    for response in answers.values():
        assert_guarded(response)


def test_the_review_page_may_run_no_script_and_the_docs_only_their_own(
    sqlite_service: Service,
) -> None:
    client = sqlite_service.client
    review = assert_guarded(client.get("/review/sign-in"))
    # No script-src: scripts fall back to default-src 'none', inline or not.
    assert "script-src" not in review
    assert review["style-src"] == review["img-src"] == review["form-action"] == ["'self'"]
    docs = assert_guarded(client.get("/docs"))
    assert docs["script-src"] == docs["style-src"] == docs["connect-src"] == ["'self'"]
