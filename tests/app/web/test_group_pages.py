"""The review page by key, over the real app and database (both backends): the queue shows a key
once, its page shows every view, one claim and one verdict (with a per-view exception) decide
it, a view of another key is refused with its name, and the filtered selection is accepted."""

from __future__ import annotations

import re

from sqlalchemy import select

from flywheel.store.models import Sample, Verdict
from tests.app.service.conftest import Service
from tests.app.service.test_review_groups import item_statuses, queue_key
from tests.app.web.test_pages import sign_in


def queue_rows(page: str) -> list[str]:
    """The keys of the queue table's rows, in order."""
    table = page.split('id="queue"', 1)[1].split("</table>", 1)[0]
    return re.findall(r'<tr data-group-key="([^"]+)"', table)


def test_the_queue_shows_a_key_once_and_its_page_decides_every_view(service: Service) -> None:
    views = queue_key(service, "k0001-board", 3, object_id="gpu_board")
    [other] = queue_key(service, "k0002-bracket", 1, first_seed=3, object_id="bracket")
    sign_in(service)
    listing = service.client.get("/review").text
    assert queue_rows(listing) == ["k0001-board", "k0002-bracket"]
    assert 'href="/review/groups/k0001-board"' in listing
    assert f'href="/review/items/{other}"' in listing  # a key of one view opens its item
    assert "2 keys waiting" in listing

    group = "/review/groups/k0001-board"
    page = service.client.get(group).text
    for item_id in views:
        assert f'src="/review/items/{item_id}/photo"' in page
    assert 'id="claim"' in page and f'name="view.{views[0]}"' not in page
    claimed = service.client.post(f"{group}/claim", follow_redirects=False)
    assert (claimed.status_code, claimed.headers["location"]) == (303, group)
    assert item_statuses(service, views) == ["claimed"] * 3
    assert queue_rows(service.client.get("/review").text) == ["k0002-bracket"]

    stranger = service.client.post(
        f"{group}/verdict", data={"decision": "accept", f"view.{other}": "reject"}
    )
    assert stranger.status_code == 422
    assert f"item {other} is a view of key k0002-bracket, not of key k0001-board" in stranger.text
    assert service.count(Verdict) == 0

    decided = service.client.post(
        f"{group}/verdict",
        data={"decision": "accept", f"view.{views[1]}": "reject", f"view.{views[2]}": ""},
        follow_redirects=False,
    )
    assert decided.status_code == 303, decided.text
    notice = service.client.get(decided.headers["location"]).text
    assert (
        "Recorded <strong>accept</strong> on 2 views, <strong>reject</strong> on 1 view" in notice
    )
    with service.session() as session:
        verdicts = {v.item_id: v.decision for v in session.scalars(select(Verdict))}
        assert verdicts == {views[0]: "accept", views[1]: "reject", views[2]: "accept"}
        keyed = session.scalars(select(Sample).where(Sample.key == "k0001-board")).all()
        assert sorted(sample.status for sample in keyed) == ["canonical", "canonical", "rejected"]


def test_the_queue_filters_and_accepts_the_selection(service: Service) -> None:
    board = queue_key(service, "k0001-board", 2, object_id="gpu_board")
    other = queue_key(service, "k0002-bracket", 1, first_seed=2, object_id="bracket")
    sign_in(service)
    filtered = service.client.get("/review", params={"object_id": "gpu_board", "source": ""}).text
    assert queue_rows(filtered) == ["k0001-board"]
    assert 'id="accept-selection"' in filtered
    assert 'id="accept-selection"' not in service.client.get("/review").text

    accepted = service.client.post(
        "/review/accept", data={"object_id": "gpu_board", "source": ""}, follow_redirects=False
    )
    assert accepted.status_code == 303
    assert accepted.headers["location"] == "/review?object_id=gpu_board&accepted=2"
    assert "Accepted 2 views" in service.client.get(accepted.headers["location"]).text
    assert item_statuses(service, board + other) == ["done", "done", "open"]
    refused = service.client.post("/review/accept", data={"object_id": ""})
    assert refused.status_code == 422 and "needs a filter" in refused.text
