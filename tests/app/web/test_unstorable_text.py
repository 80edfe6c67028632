"""The review page refuses text the database cannot store as 422 naming the field, on both
backends, before any query: its forms (urlencoded or multipart), cookie, path and query."""

from __future__ import annotations

from typing import Any

import pytest

from app.web.review_session import COOKIE
from flywheel.store import review_items
from flywheel.store.models import Verdict
from tests.app.service.conftest import Service
from tests.app.service.errors import assert_unstorable
from tests.app.web.conftest import queue_saturated_scan, review_item_of

NUL = "a\x00b"


def form_request(form: str, fields: dict[str, str]) -> dict[str, Any]:
    """Request arguments sending ``fields`` as the browser's urlencoded form, or as multipart."""
    if form == "urlencoded":
        return {"data": fields}
    return {"files": {name: (None, value) for name, value in fields.items()}}


def sign_in(service: Service) -> None:
    response = service.client.post(
        "/review/sign-in", data={"api_key": service.keys["reviewer"]}, follow_redirects=False
    )
    assert response.status_code == 303, response.text


@pytest.mark.parametrize("form", ["urlencoded", "multipart"])
def test_sign_in_refuses_a_key_with_a_nul(service: Service, form: str) -> None:
    response = service.client.post(
        "/review/sign-in", follow_redirects=False, **form_request(form, {"api_key": "shd_a\x00b_c"})
    )
    assert_unstorable(response, "api_key")
    assert "set-cookie" not in response.headers


def test_a_cookie_with_a_nul_is_refused(service: Service) -> None:
    # An octal escape in a quoted cookie value is decoded into the character itself.
    response = service.client.get(
        "/review", headers={"Cookie": f'{COOKIE}="a\\000b"'}, follow_redirects=False
    )
    assert_unstorable(response, f"cookie.{COOKIE}")


@pytest.mark.parametrize(
    ("path", "field"),
    [("/review/items/ab%00cd", "path.item_id"), ("/review?decided=ab%00cd", "decided")],
)
def test_a_signed_in_page_refuses_a_nul_in_its_path_or_query(
    service: Service, path: str, field: str
) -> None:
    sign_in(service)
    assert_unstorable(service.client.get(path), field)


@pytest.mark.parametrize("form", ["urlencoded", "multipart"])
@pytest.mark.parametrize(
    "fields",
    [
        {"decision": "accept", "criterion": "other", "note": NUL},
        {"decision": "revise", "instruction": f"check the {NUL} joints"},
    ],
)
def test_a_verdict_form_with_a_nul_is_refused_and_the_item_stays_claimed(
    service: Service, photo: bytes, form: str, fields: dict[str, str]
) -> None:
    sample_id = queue_saturated_scan(service.client, service.keys["cell"], photo)
    item = (
        f"/review/items/{review_item_of(service.client, service.keys['reviewer'], sample_id)['id']}"
    )
    sign_in(service)
    assert service.client.post(f"{item}/claim", follow_redirects=False).status_code == 303
    response = service.client.post(
        f"{item}/verdict", follow_redirects=False, **form_request(form, fields)
    )
    field = "note" if "note" in fields else "instruction"
    assert_unstorable(response, field)
    assert service.count(Verdict) == 0
    with service.session() as session:
        assert review_items.get_item(session, item.rsplit("/", 1)[1]).status == "claimed"
