"""schemathesis against the app's own OpenAPI document: no 5xx, no answer that breaks its schema.

Each operation of the document gets a bounded number of generated requests, sent with a valid
admin key to a running app on a migrated SQLite database with the small model active.
"""

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.python import asgi
from schemathesis.specs.openapi.checks import positive_data_acceptance
from schemathesis.specs.openapi.schemas import OpenApiSchema

from app.main import create_app
from app.settings import Settings
from flywheel.store.database import sqlite_url, upgrade
from tests.app.service.conftest import Artifact, create_keys, register

MAX_EXAMPLES = 15
CONTENT_RULES = {
    ("/v1/recommend", "post"): "whether the bytes are a decodable photo under the pixel limit",
    ("/v1/review/{item_id}/verdict", "post"): "which decisions take corrections",
    ("/v1/review/groups/{key}/verdict", "post"): "which decisions take corrections",
    ("/v1/review/groups/accept", "post"): "that at least one filter is given",
}
"""Operations whose valid requests depend on more than JSON Schema can say: a schema-valid
request may be refused with a documented 4xx, so only the check that schema-valid data is
accepted is left out for them; every other check (no 5xx, documented statuses, response
schemas, headers) still runs."""

OPERATIONS = [
    (path, method)
    for path, item in create_app(Settings(data_dir=Path("unused"))).openapi()["paths"].items()
    for method in item
]


@pytest.fixture(scope="module")
def api(
    tmp_path_factory: pytest.TempPathFactory, model: Artifact
) -> Iterator[tuple[OpenApiSchema, str]]:
    """The loaded document of a running app, and an admin key for it."""
    root = tmp_path_factory.mktemp("openapi")
    url = sqlite_url(root / "scanhd.db")
    upgrade(url)
    register(url, model, active=model.version)
    key = create_keys(url, ("admin", "admin"))["admin"]
    app = create_app(Settings(data_dir=root / "data", database_url=url))
    try:
        yield schemathesis.openapi.from_asgi("/openapi.json", app), key
    finally:
        asgi.shutdown_lifespans()


@pytest.mark.parametrize(
    ("path", "method"), OPERATIONS, ids=[f"{m.upper()} {p}" for p, m in OPERATIONS]
)
def test_the_api_keeps_its_documented_contract(
    api: tuple[OpenApiSchema, str], path: str, method: str
) -> None:
    schema, key = api
    operation = schema[path][method]

    @given(case=operation.as_strategy())
    @settings(
        max_examples=MAX_EXAMPLES,
        deadline=None,
        suppress_health_check=list(HealthCheck),
        derandomize=True,
        database=None,
    )
    def check(case: Any) -> None:
        excluded = [positive_data_acceptance] if (path, method) in CONTENT_RULES else []
        case.call_and_validate(headers={"X-API-Key": key}, excluded_checks=excluded)

    check()
