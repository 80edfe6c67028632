"""Text the database cannot store (a NUL character) is refused as 422 naming the field, on both
backends, before it reaches a query: in JSON bodies, multipart fields, path and query."""

from __future__ import annotations

import base64
from typing import Any

import pytest

from flywheel.store import review_items
from flywheel.store.models import Feedback, RecommendationRecord, Verdict
from tests.app.service.conftest import Service
from tests.app.service.errors import assert_unstorable
from tests.app.web.conftest import queue_saturated_scan, review_item_of

NUL = "a\x00b"
VALID_FIELDS = {
    "instruction": "check the solder joints up close",
    "cell_id": "cell-07",
    "client_request_id": "job-1",
}


@pytest.mark.parametrize("field", sorted(VALID_FIELDS))
@pytest.mark.parametrize("form", ["multipart", "json"])
def test_recommend_refuses_a_nul_in_any_text_field_and_stores_nothing(
    service: Service, photo: bytes, form: str, field: str
) -> None:
    fields = {**VALID_FIELDS, field: f"check the {NUL} joints"}
    if form == "multipart":
        response = service.recommend(photo, key="cell", **fields)
    else:
        body = {"image_base64": base64.b64encode(photo).decode(), **fields}
        response = service.client.post("/v1/recommend", json=body, headers=service.headers("cell"))
    assert_unstorable(response, field)
    assert service.count(RecommendationRecord) == 0
    assert service.stored_photos() == []


@pytest.fixture
def recommendation_id(service: Service, photo: bytes) -> str:
    response = service.recommend(photo)
    assert response.status_code == 200, response.text
    return str(response.json()["recommendation_id"])


@pytest.mark.parametrize("field", ["note", "client_feedback_id", "recommendation_id"])
def test_feedback_refuses_a_nul_in_any_text_field_and_stores_nothing(
    service: Service, recommendation_id: str, field: str
) -> None:
    advice = service.client.get(
        f"/v1/recommendations/{recommendation_id}", headers=service.headers("cell")
    ).json()
    body = {
        "recommendation_id": recommendation_id,
        "parameters_used": {name: choice["value"] for name, choice in advice["parameters"].items()},
        "outcome": "ok",
        field: NUL,
    }
    response = service.client.post("/v1/feedback", json=body, headers=service.headers("cell"))
    assert_unstorable(response, field)
    assert service.count(Feedback) == 0


@pytest.mark.parametrize(
    ("verdict", "field"),
    [
        ({"decision": "revise", "instruction": f"check the {NUL} joints"}, "instruction"),
        (
            {"decision": "accept", "feedback": [{"criterion": "other", "note": NUL}]},
            "feedback.0.note",
        ),
    ],
)
def test_a_verdict_with_text_the_database_cannot_store_leaves_the_item_claimed(
    service: Service, photo: bytes, verdict: dict[str, Any], field: str
) -> None:
    sample_id = queue_saturated_scan(service.client, service.keys["cell"], photo)
    item_id = review_item_of(service.client, service.keys["reviewer"], sample_id)["id"]
    reviewer = service.headers("reviewer")
    assert service.client.post(f"/v1/review/{item_id}/claim", headers=reviewer).status_code == 200
    response = service.client.post(f"/v1/review/{item_id}/verdict", json=verdict, headers=reviewer)
    assert_unstorable(response, field)
    assert service.count(Verdict) == 0
    with service.session() as session:
        assert review_items.get_item(session, item_id).status == "claimed"


@pytest.mark.parametrize(
    ("method", "path", "key", "field"),
    [
        ("GET", "/v1/samples/ab%00cd", "reviewer", "path.sample_id"),
        ("GET", "/v1/samples/ab%00cd/photo", "reviewer", "path.sample_id"),
        ("GET", "/v1/recommendations/ab%00cd", "cell", "path.recommendation_id"),
        ("GET", "/v1/review/ab%00cd", "reviewer", "path.item_id"),
        ("POST", "/v1/review/ab%00cd/claim", "reviewer", "path.item_id"),
        ("POST", "/v1/review/ab%00cd/release", "reviewer", "path.item_id"),
        ("GET", "/v1/models/retrain/ab%00cd", "admin", "path.job_id"),
        ("POST", "/v1/models/ab%00cd/activate", "admin", "path.version"),
        ("GET", "/v1/samples?key=a%00b", "reviewer", "key"),
    ],
)
def test_a_nul_in_the_path_or_query_is_refused(
    service: Service, method: str, path: str, key: str, field: str
) -> None:
    response = service.client.request(method, path, headers=service.headers(key))
    assert_unstorable(response, field)
