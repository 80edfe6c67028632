"""Statuses, sources, roles and outcomes in the API: listed in the OpenAPI document, refused by
name outside their vocabulary, and served as the same strings."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from app.main import create_app
from app.settings import Settings
from tests.app.service.conftest import Service
from tests.app.service.errors import assert_error

SAMPLE_STATUSES = ["candidate", "needs_review", "canonical", "rejected"]
PROVENANCES = ["world", "import", "feedback", "review"]
REVIEW_SOURCES = ["check", "live", "feedback"]
RETRAIN_KINDS = ["incremental", "full"]
DECISIONS = ["accept", "revise", "reject"]

BODY_FIELDS = [
    ("SamplePublic", "status", SAMPLE_STATUSES),
    ("SamplePublic", "provenance", PROVENANCES),
    ("SamplePublic", "split", ["train", "holdout"]),
    ("ReviewItemPublic", "status", ["open", "claimed", "done"]),
    ("ReviewItemPublic", "source", REVIEW_SOURCES),
    ("ReviewGroupPublic", "sources", REVIEW_SOURCES),
    ("BulkAcceptCreate", "source", REVIEW_SOURCES),
    ("RetrainCreate", "kind", RETRAIN_KINDS),
    ("RetrainJobPublic", "kind", RETRAIN_KINDS),
    (
        "RetrainJobPublic",
        "status",
        ["queued", "running", "promoted", "rejected", "skipped", "failed", "abandoned"],
    ),
    (
        "FeedbackCreate",
        "outcome",
        ["ok", "saturated", "clipped", "dropouts", "too_sparse", "other"],
    ),
    ("VerdictCreate", "decision", DECISIONS),
    ("VerdictPublic", "decision", DECISIONS),
    (
        "FeedbackNoteCreate",
        "criterion",
        ["instruction", "appearance", "cross_view", "physical", "parameters", "other"],
    ),
]
QUERY_FIELDS = [
    ("/v1/samples", "status", SAMPLE_STATUSES),
    ("/v1/samples", "provenance", PROVENANCES),
    ("/v1/review/groups", "source", REVIEW_SOURCES),
]


@pytest.fixture(scope="module")
def document() -> dict[str, Any]:
    return create_app(Settings(data_dir=Path("unused"))).openapi()


def enum_values(document: dict[str, Any], schema: dict[str, Any]) -> list[str]:
    """The one ``enum`` a field's schema allows, through references, nulls and array items."""
    if "$ref" in schema:
        return enum_values(document, document["components"]["schemas"][schema["$ref"][21:]])
    if "items" in schema:
        return enum_values(document, schema["items"])
    options = [option for option in schema.get("anyOf", []) if option.get("type") != "null"]
    if options:
        (option,) = options
        return enum_values(document, option)
    values: list[str] = schema["enum"]
    return values


@pytest.mark.parametrize(("model", "field", "values"), BODY_FIELDS)
def test_the_openapi_document_lists_the_values_of_each_body_field(
    document: dict[str, Any], model: str, field: str, values: list[str]
) -> None:
    schema = document["components"]["schemas"][model]["properties"][field]
    assert enum_values(document, schema) == values


@pytest.mark.parametrize(("path", "name", "values"), QUERY_FIELDS)
def test_the_openapi_document_lists_the_values_of_each_query_filter(
    document: dict[str, Any], path: str, name: str, values: list[str]
) -> None:
    (parameter,) = [p for p in document["paths"][path]["get"]["parameters"] if p["name"] == name]
    assert enum_values(document, parameter["schema"]) == values


@pytest.mark.parametrize(("path", "name", "values"), QUERY_FIELDS)
def test_a_filter_outside_its_vocabulary_is_refused_naming_the_field(
    sqlite_service: Service, path: str, name: str, values: list[str]
) -> None:
    response = sqlite_service.client.get(
        path, params={name: "archived"}, headers=sqlite_service.headers("reviewer")
    )
    error = assert_error(response, 422, "validation_error")
    assert error["field"] == name
    assert all(value in error["message"] for value in values)


def test_samples_are_filtered_and_served_by_the_same_strings(
    service: Service, photo: bytes
) -> None:
    recommendation = service.recommend(photo).json()
    feedback = {
        "recommendation_id": recommendation["recommendation_id"],
        "parameters_used": {
            name: choice["value"] for name, choice in recommendation["parameters"].items()
        },
        "outcome": "saturated",
    }
    sample_id = service.client.post(
        "/v1/feedback", json=feedback, headers=service.headers("cell")
    ).json()["sample_id"]
    reviewer = service.headers("reviewer")
    listed = service.client.get(
        "/v1/samples", params={"status": "needs_review", "provenance": "feedback"}, headers=reviewer
    ).json()
    assert [sample["id"] for sample in listed["data"]] == [sample_id]
    assert {key: listed["data"][0][key] for key in ("status", "provenance", "split")} == {
        "status": "needs_review",
        "provenance": "feedback",
        "split": "train",
    }
    for status in ("candidate", "canonical", "rejected"):
        other = service.client.get("/v1/samples", params={"status": status}, headers=reviewer)
        assert other.json()["count"] == 0
