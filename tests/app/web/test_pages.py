"""The review page over the real app and database (both backends): sign-in, refusals, pages."""

from __future__ import annotations

import hashlib
from datetime import timedelta
from typing import Any

import pytest
from sqlalchemy import select, update

from app.web.review_session import COOKIE
from flywheel.review import queue
from flywheel.store import keys, review_items
from flywheel.store.database import transaction
from flywheel.store.models import ReviewSession, utc_now
from flywheel.store.review_sessions import open_session
from scanhd.profile import SensorProfile
from tests.app.service.conftest import Service
from tests.app.web.conftest import queue_saturated_scan, review_item_of


def sign_in(service: Service, name: str = "reviewer", base: str = "") -> Any:
    return service.client.post(
        f"{base}/review/sign-in", data={"api_key": service.keys[name]}, follow_redirects=False
    )


@pytest.fixture
def queued_item(service: Service, photo: bytes) -> dict[str, Any]:
    sample_id = queue_saturated_scan(service.client, service.keys["cell"], photo)
    return review_item_of(service.client, service.keys["reviewer"], sample_id)


def session_token(response: Any) -> str:
    """The session token a sign-in answer sets in its cookie."""
    cookie = response.headers["set-cookie"]
    assert cookie.startswith(f"{COOKIE}=")
    return str(cookie.removeprefix(f"{COOKIE}=").split(";", 1)[0])


def stored_sessions(service: Service) -> list[ReviewSession]:
    with service.session() as session:
        return list(session.scalars(select(ReviewSession)))


def with_cookie(token: str) -> dict[str, str]:
    return {"Cookie": f"{COOKIE}={token}"}


def test_sign_in_keeps_a_random_session_id_not_the_key_in_a_strict_cookie(
    service: Service,
) -> None:
    plain = service.keys["reviewer"]
    response = sign_in(service)
    assert (response.status_code, response.headers["location"]) == (303, "/review")
    cookie = response.headers["set-cookie"]
    token = session_token(response)
    assert plain not in cookie and plain.split("_", 2)[2] not in cookie
    assert len(token) >= 40
    hours = service.state.settings.review_session_hours
    for attribute in ("HttpOnly", "Path=/review", "SameSite=strict", f"Max-Age={hours * 3600:.0f}"):
        assert attribute in cookie
    assert "Secure" not in cookie
    # The database keeps only the token's sha256, and nothing of the key.
    with service.session() as session:
        (row,) = session.execute(select(ReviewSession.__table__)).all()
    assert row.token_sha256 == hashlib.sha256(token.encode()).hexdigest()
    assert not any(secret in str(value) for value in row for secret in (token, plain))

    page = service.client.get("/review")
    assert page.status_code == 200
    assert "Signed in as <strong>reviewer</strong>" in page.text
    assert plain not in page.text and token not in page.text

    again = sign_in(service)
    assert session_token(again) != token
    assert len(stored_sessions(service)) == 1  # the new sign-in replaced this browser's session
    assert "Secure" in sign_in(service, base="https://testserver").headers["set-cookie"]


def test_signing_out_ends_the_session_on_the_server(service: Service) -> None:
    token = session_token(sign_in(service))
    signed_out = service.client.post("/review/sign-out", follow_redirects=False)
    assert signed_out.headers["location"] == "/review/sign-in"
    assert f'{COOKIE}=""' in signed_out.headers["set-cookie"]
    assert stored_sessions(service) == []
    # A copy of the cookie taken before the sign-out no longer opens a page.
    replayed = service.client.get("/review", headers=with_cookie(token), follow_redirects=False)
    assert (replayed.status_code, replayed.headers["location"]) == (303, "/review/sign-in")


def test_an_expired_session_or_a_key_in_the_cookie_does_not_open_a_page(
    service: Service,
) -> None:
    token = session_token(sign_in(service))
    assert service.client.get("/review", headers=with_cookie(token)).status_code == 200
    with transaction(service.state.sessions) as session:
        open_session(session, keys.authenticate(session, service.keys["admin"]), timedelta(hours=1))
    with transaction(service.state.sessions) as session:  # the shift is over
        session.execute(update(ReviewSession).values(expires_at=utc_now() - timedelta(seconds=1)))
    for cookie in (token, service.keys["reviewer"], "made-up"):
        response = service.client.get(
            "/review", headers=with_cookie(cookie), follow_redirects=False
        )
        assert (response.status_code, response.headers["location"]) == (303, "/review/sign-in")
    sign_in(service)
    assert len(stored_sessions(service)) == 1  # a sign-in clears every expired session


@pytest.mark.parametrize(
    ("key", "status", "message"),
    [
        ("shd_0123456789ab_not-a-real-secret", 401, "the API key is not valid"),
        ("", 401, "an API key is required"),
        ("cell", 403, "has role cell; this needs role reviewer"),
    ],
)
def test_a_bad_key_shows_the_sign_in_page_with_the_reason(
    service: Service, key: str, status: int, message: str
) -> None:
    plain = service.keys.get(key, key)
    response = service.client.post(
        "/review/sign-in", data={"api_key": plain}, follow_redirects=False
    )
    assert response.status_code == status
    assert message in response.text
    assert 'id="api-key"' in response.text
    assert "set-cookie" not in response.headers
    assert not plain or plain not in response.text


def test_admins_may_sign_in_and_a_revoked_key_ends_the_page_session(service: Service) -> None:
    assert sign_in(service, "admin").status_code == 303
    assert service.client.get("/review").status_code == 200
    with transaction(service.state.sessions) as session:
        keys.revoke_key(session, "admin")
    assert stored_sessions(service) == []
    response = service.client.get("/review", follow_redirects=False)
    assert (response.status_code, response.headers["location"]) == (303, "/review/sign-in")
    assert f'{COOKIE}=""' in response.headers["set-cookie"]


def test_every_page_without_a_valid_cookie_redirects_to_sign_in(
    service: Service, queued_item: dict[str, Any]
) -> None:
    item = f"/review/items/{queued_item['id']}"
    for method, path in [
        ("GET", "/review"),
        ("GET", item),
        ("GET", f"{item}/photo"),
        ("POST", f"{item}/claim"),
        ("POST", f"{item}/verdict"),
    ]:
        response = service.client.request(method, path, follow_redirects=False)
        assert (response.status_code, response.headers["location"]) == (303, "/review/sign-in")
    with service.session() as session:
        assert review_items.get_item(session, queued_item["id"]).status == "open"


def test_refused_actions_show_the_item_with_the_reason_and_its_status(
    service: Service, queued_item: dict[str, Any]
) -> None:
    item = f"/review/items/{queued_item['id']}"
    sign_in(service)
    unclaimed = service.client.post(f"{item}/verdict", data={"decision": "accept"})
    assert unclaimed.status_code == 409
    assert "is not claimed by reviewer; claim it first" in unclaimed.text
    assert queued_item["sample"]["instruction"] in unclaimed.text

    claimed = service.client.post(f"{item}/claim", follow_redirects=False)
    assert (claimed.status_code, claimed.headers["location"]) == (303, item)
    assert 'id="release"' in service.client.get(item).text
    with transaction(service.state.sessions) as session:
        admin = keys.authenticate(session, service.keys["admin"])
        admin_token = open_session(session, admin, timedelta(hours=1))
    taken = service.client.post(f"{item}/claim", headers=with_cookie(admin_token))
    assert taken.status_code == 409
    assert "is claimed by reviewer" in taken.text

    bad_level = service.client.post(
        f"{item}/verdict", data={"decision": "revise", "parameter.exposure_time": "90"}
    )
    assert bad_level.status_code == 422
    assert "exposure_time" in bad_level.text
    unchanged = service.client.post(f"{item}/verdict", data={"decision": "revise"})
    assert unchanged.status_code == 422
    assert "a revision needs corrected parameters or instruction" in unchanged.text
    with service.session() as session:
        assert review_items.get_item(session, queued_item["id"]).status == "claimed"

    accepted = service.client.post(
        f"{item}/verdict",
        data={"decision": "accept", "criterion": "other", "note": "glare was the cell's"},
        follow_redirects=False,
    )
    assert accepted.headers["location"] == f"/review?decided={queued_item['id']}"
    notice = service.client.get(accepted.headers["location"]).text
    assert "Recorded <strong>accept</strong>" in notice
    assert "is now <strong>canonical</strong>" in notice
    sample = service.client.get(
        f"/v1/samples/{queued_item['sample']['id']}", headers=service.headers("reviewer")
    ).json()
    assert sample["status"] == "canonical"
    assert (
        sample["history"][-1]["reason"] == "review accept by reviewer (other: glare was the cell's)"
    )
    assert service.client.get(item).status_code == 200  # a decided item still shows
    assert service.client.get("/review/items/nonexistent").status_code == 404


def test_a_live_item_shows_scores_and_the_suggestion_and_serves_its_photo(
    service: Service, photo: bytes, profile: SensorProfile
) -> None:
    answer = service.recommend(photo).json()
    suggested = {"exposure_time": 60, "light_intensity": "low"}
    with transaction(service.state.sessions) as session:
        row = queue.enqueue(
            session,
            source="live",
            reasons=[{"name": "review_recommended", "passed": False, "reason": "low margins"}],
            uncertainty=0.7,
            recommendation_id=answer["recommendation_id"],
        )
        # What a refiner proposes (set here, as the recommendation may already be queued).
        row.suggestion = {
            "parameters": suggested,
            "instruction": "inspect the solder joints closely",
            "rationale": "mirror-like pads saturate at long exposures",
        }
        item = row.id
    sign_in(service)
    service.client.post(f"/review/items/{item}/claim")
    page = service.client.get(f"/review/items/{item}").text
    for name, choice in answer["parameters"].items():
        for score in choice["scores"].values():
            assert f"{score:.3f}" in page
        assert f"{choice['margin']:.3f}" in page
        assert profile.spec(name).label in page
    leads = {
        name: sorted(choice["scores"].values(), reverse=True)[:2]
        for name, choice in answer["parameters"].items()
    }
    closest = min(leads, key=lambda name: leads[name][0] - leads[name][1])
    margin = leads[closest][0] - leads[closest][1]
    assert f"least sure of {closest} (margin {margin:.3f})" in page
    assert "mirror-like pads saturate at long exposures" in page
    assert '<option value="60" selected>' in page
    assert '<option value="low" selected>' in page
    assert "inspect the solder joints closely</textarea>" in page

    served = service.client.get(f"/review/items/{item}/photo")
    assert (served.status_code, served.headers["content-type"]) == (200, "image/jpeg")
    assert served.content == photo


def test_the_page_stays_out_of_the_openapi_document(service: Service) -> None:
    paths = service.client.get("/openapi.json").json()["paths"]
    assert "/v1/review/queue" in paths
    assert not [path for path in paths if path.startswith("/review")]
