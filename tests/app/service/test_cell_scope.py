"""Cell keys see, and report on, only their own recommendations unless granted every cell's."""

from pathlib import Path
from typing import Any

import pytest

from app.cli.main import main
from flywheel.store.database import make_engine, session_factory, transaction
from flywheel.store.keys import authenticate, create_key
from flywheel.store.models import Feedback, Sample
from tests.app.service.conftest import Service
from tests.app.service.errors import assert_error


def feedback_on(recommendation: dict[str, Any]) -> dict[str, Any]:
    return {
        "recommendation_id": recommendation["recommendation_id"],
        "parameters_used": {
            name: choice["value"] for name, choice in recommendation["parameters"].items()
        },
        "outcome": "ok",
    }


@pytest.fixture
def line_controller(service: Service) -> str:
    """A cell key granted every cell's recommendations."""
    with transaction(service.state.sessions) as session:
        _, plain = create_key(session, "cell", "line controller", sees_all_cells=True)
    return plain


def test_another_cells_recommendation_is_not_found_for_reading_or_feedback(
    service: Service, photo: bytes
) -> None:
    mine = service.recommend(photo, key="cell").json()
    path = f"/v1/recommendations/{mine['recommendation_id']}"
    assert service.client.get(path, headers=service.headers("cell")).status_code == 200

    # The answer of a recommendation that does not exist: nothing tells that this one does.
    other = service.client.get(path, headers=service.headers("cell-b"))
    assert assert_error(other, 404, "not_found")["message"] == (
        f"recommendation {mine['recommendation_id']} does not exist"
    )

    before = (service.count(Feedback), service.count(Sample))
    refused = service.client.post(
        "/v1/feedback", json=feedback_on(mine), headers=service.headers("cell-b")
    )
    assert assert_error(refused, 404, "not_found")["message"] == (
        f"recommendation {mine['recommendation_id']} does not exist"
    )
    assert (service.count(Feedback), service.count(Sample)) == before

    for name in ("reviewer", "admin"):
        assert service.client.get(path, headers=service.headers(name)).status_code == 200
    accepted = service.client.post(
        "/v1/feedback", json=feedback_on(mine), headers=service.headers("cell")
    )
    assert accepted.status_code == 201, accepted.text


def test_a_key_granted_every_cell_reads_and_reports_on_them(
    service: Service, photo: bytes, line_controller: str
) -> None:
    theirs = service.recommend(photo, key="cell-b").json()
    headers = {"X-API-Key": line_controller}
    read = service.client.get(f"/v1/recommendations/{theirs['recommendation_id']}", headers=headers)
    assert (read.status_code, read.json()["recommendation_id"]) == (
        200,
        theirs["recommendation_id"],
    )
    reported = service.client.post("/v1/feedback", json=feedback_on(theirs), headers=headers)
    assert reported.status_code == 201, reported.text
    detail = service.client.get(
        f"/v1/recommendations/{theirs['recommendation_id']}", headers=service.headers("cell-b")
    ).json()
    assert [item["feedback_id"] for item in detail["feedback"]] == [reported.json()["feedback_id"]]


def test_the_grant_through_the_cli(
    monkeypatch: pytest.MonkeyPatch,
    blank_database: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setenv("SCANHD_DATABASE_URL", blank_database)
    monkeypatch.setenv("SCANHD_DATA_DIR", str(tmp_path / "data"))
    assert main(["db", "upgrade"]) == 0
    capsys.readouterr()
    created = {}
    for name, flags in (("line 3", []), ("line controller", ["--all-cells"])):
        assert main(["keys", "create", "--role", "cell", "--name", name, *flags]) == 0
        created[name] = capsys.readouterr().out.splitlines()[0]
    assert main(["keys", "create", "--role", "reviewer", "--name", "ana", "--all-cells"]) == 1
    assert "only cell keys take a grant" in capsys.readouterr().err
    engine = make_engine(blank_database)
    try:
        with session_factory(engine)() as session:
            callers = {name: authenticate(session, plain) for name, plain in created.items()}
    finally:
        engine.dispose()
    assert callers["line 3"].recommendations_of == callers["line 3"].key_id
    assert callers["line controller"].sees_all_cells
    assert callers["line controller"].recommendations_of is None
    assert main(["keys", "list"]) == 0
    listing = capsys.readouterr().out.splitlines()
    assert [line.endswith("(all cells)") for line in listing] == [False, True]
