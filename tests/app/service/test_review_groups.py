"""The review queue by key over HTTP, on both backends: listing with filters, one claim and one
verdict per key with per-view exceptions, bad view lists refused by name, bulk accept."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from sqlalchemy import select

from flywheel.review import queue
from flywheel.store import review_items
from flywheel.store.database import transaction
from flywheel.store.models import Sample, SampleEvent, Verdict
from tests.app.service.conftest import Service
from tests.flywheel.review.test_queue import add_sample
from tests.flywheel.store.conftest import ADVICE


def queue_key(
    service: Service, key: str, views: int, first_seed: int = 0, **fields: Any
) -> list[str]:
    """``views`` samples of ``key`` queued by a failing check; their item ids."""
    ids = []
    with transaction(service.state.sessions) as session:
        for seed in range(first_seed, first_seed + views):
            sample = add_sample(session, service.state.photos, seed, key=key, **fields)
            reasons = [{"name": "physical", "passed": False, "reason": "exposure too long"}]
            item = queue.enqueue(
                session, source="check", reasons=reasons, uncertainty=0.1, sample_id=sample.id
            )
            ids.append(item.id)
    return ids


def item_statuses(service: Service, item_ids: list[str]) -> list[str]:
    with service.session() as session:
        return [review_items.get_item(session, item_id).status for item_id in item_ids]


def test_a_key_is_listed_claimed_and_decided_once_with_a_per_view_exception(
    service: Service,
) -> None:
    views = queue_key(service, "k0001-board", 3, object_id="gpu_board")
    queue_key(service, "k0002-bracket", 1, first_seed=3, object_id="bracket")
    reviewer = service.headers("reviewer")
    listing = service.client.get(
        "/v1/review/groups", params={"object_id": "gpu_board"}, headers=reviewer
    )
    assert listing.status_code == 200, listing.text
    assert listing.json()["count"] == 1
    [group] = listing.json()["data"]
    assert group["key"] == "k0001-board" and group["criteria"] == ["physical"]
    assert [view["id"] for view in group["views"]] == views

    claimed = service.client.post("/v1/review/groups/k0001-board/claim", headers=reviewer)
    assert claimed.status_code == 200, claimed.text
    assert claimed.json()["claimed_by"] == "reviewer"
    assert {view["claimed_by"] for view in claimed.json()["views"]} == {"reviewer"}
    taken = service.client.post(
        "/v1/review/groups/k0001-board/claim", headers=service.headers("admin")
    )
    assert taken.status_code == 409 and "claimed by reviewer" in taken.json()["error"]["message"]

    corrected = {**ADVICE, "exposure_time": 60}
    verdict = {
        "decision": "accept",
        "views": [{"item_id": views[1], "decision": "revise", "parameters": corrected}],
    }
    response = service.client.post(
        "/v1/review/groups/k0001-board/verdict", json=verdict, headers=reviewer
    )
    assert response.status_code == 200, response.text
    decided = {entry["item_id"]: entry["decision"] for entry in response.json()["verdicts"]}
    assert decided == {views[0]: "accept", views[1]: "revise", views[2]: "accept"}
    assert item_statuses(service, views) == ["done"] * 3
    again = service.client.post(
        "/v1/review/groups/k0001-board/verdict", json={"decision": "reject"}, headers=reviewer
    )
    assert again.status_code == 409 and "already decided" in again.json()["error"]["message"]
    assert service.count(Verdict) == 3


def test_a_view_list_naming_a_view_of_another_key_is_a_422_naming_it(service: Service) -> None:
    views = queue_key(service, "k0001-board", 2)
    [stranger] = queue_key(service, "k0002-bracket", 1, first_seed=2)
    reviewer = service.headers("reviewer")
    assert service.client.post("/v1/review/groups/k0001-board/claim", headers=reviewer).is_success
    verdict = {
        "decision": "accept",
        "views": [
            {"item_id": views[0], "decision": "reject"},
            {"item_id": stranger, "decision": "reject"},
        ],
    }
    response = service.client.post(
        "/v1/review/groups/k0001-board/verdict", json=verdict, headers=reviewer
    )
    assert response.status_code == 422, response.text
    error = response.json()["error"]
    assert error["field"] == "views[1].item_id"
    assert error["message"] == (
        f"item {stranger} is a view of key k0002-bracket, not of key k0001-board"
    )
    assert service.count(Verdict) == 0
    assert item_statuses(service, [*views, stranger]) == ["claimed", "claimed", "open"]


def test_two_group_verdicts_sent_at_once_get_one_409(service: Service) -> None:
    views = queue_key(service, "k0001-board", 3)
    reviewer = service.headers("reviewer")
    assert service.client.post("/v1/review/groups/k0001-board/claim", headers=reviewer).is_success
    barrier = threading.Barrier(2)

    def send(decision: str) -> Any:
        barrier.wait()
        return service.client.post(
            "/v1/review/groups/k0001-board/verdict", json={"decision": decision}, headers=reviewer
        )

    with ThreadPoolExecutor(2) as pool:
        answers = list(pool.map(send, ["accept", "reject"]))
    assert sorted(answer.status_code for answer in answers) == [200, 409], [a.text for a in answers]
    [refused] = [answer for answer in answers if answer.status_code == 409]
    assert "already decided" in refused.json()["error"]["message"]
    assert service.count(Verdict) == 3
    assert item_statuses(service, views) == ["done"] * 3


def test_bulk_accept_writes_the_audit_rows_of_single_verdicts_and_needs_a_filter(
    service: Service,
) -> None:
    board = queue_key(service, "k0001-board", 2, object_id="gpu_board")
    other = queue_key(service, "k0002-bracket", 1, first_seed=2, object_id="bracket")
    refused = service.client.post(
        "/v1/review/groups/accept", json={}, headers=service.headers("reviewer")
    )
    assert refused.status_code == 422 and refused.json()["error"]["field"] == "filter"
    forbidden = service.client.post(
        "/v1/review/groups/accept", json={"object_id": "gpu_board"}, headers=service.headers("cell")
    )
    assert forbidden.status_code == 403
    for role in ("admin", "reviewer"):
        response = service.client.post(
            "/v1/review/groups/accept",
            json={"object_id": "gpu_board"},
            headers=service.headers(role),
        )
        assert response.status_code == 200, response.text
        expected = {"k0001-board": 2} if role == "admin" else {}
        assert response.json() == {"accepted": expected, "skipped": {}}
    assert item_statuses(service, board + other) == ["done", "done", "open"]
    with service.session() as session:
        verdicts = session.scalars(select(Verdict)).all()
        assert sorted(verdict.item_id for verdict in verdicts) == sorted(board)
        assert {(verdict.reviewer, verdict.decision) for verdict in verdicts} == {
            ("admin", "accept")
        }
        for verdict in verdicts:
            sample = session.get(Sample, verdict.sample_id)
            assert sample is not None and sample.status == "canonical"
            events = session.scalars(
                select(SampleEvent).where(
                    SampleEvent.sample_id == sample.id, SampleEvent.action == "status"
                )
            ).all()
            assert [(event.actor, event.reason) for event in events] == [
                ("admin", "review accept by admin")
            ]
