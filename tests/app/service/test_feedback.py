from typing import Any

import pytest

from flywheel.store.models import Feedback, Sample, SampleEvent
from scanhd.profile import SensorProfile
from tests.app.service.conftest import Service
from tests.app.service.errors import assert_error
from tests.canonical import another_level


def advice_of(recommendation: dict[str, Any]) -> dict[str, Any]:
    return {name: choice["value"] for name, choice in recommendation["parameters"].items()}


@pytest.fixture
def recommendation(service: Service, photo: bytes) -> dict[str, Any]:
    response = service.recommend(photo, cell_id="cell-07")
    assert response.status_code == 200
    body: dict[str, Any] = response.json()
    return body


def send(service: Service, body: dict[str, Any], key: str = "cell") -> Any:
    return service.client.post("/v1/feedback", json=body, headers=service.headers(key))


@pytest.mark.parametrize(
    "outcome", ["ok", "saturated", "clipped", "dropouts", "too_sparse", "other"]
)
def test_feedback_that_follows_the_advice_agrees(
    service: Service, recommendation: dict[str, Any], outcome: str
) -> None:
    response = send(
        service,
        {
            "recommendation_id": recommendation["recommendation_id"],
            "parameters_used": advice_of(recommendation),
            "outcome": outcome,
        },
    )
    assert response.status_code == 201, response.text
    body = response.json()
    assert (body["outcome"], body["disagrees"], body["disagreements"]) == (outcome, False, [])
    assert body["parameters_used"] == advice_of(recommendation)


def test_feedback_names_what_disagrees_and_becomes_a_candidate_sample(
    service: Service, recommendation: dict[str, Any], profile: SensorProfile
) -> None:
    used = advice_of(recommendation)
    used["exposure_time"] = 60 if used["exposure_time"] != 60 else 120
    used["light_intensity"] = another_level(profile, "light_intensity", used["light_intensity"])
    response = send(
        service,
        {
            "recommendation_id": recommendation["recommendation_id"],
            "parameters_used": used,
            "outcome": "saturated",
            "note": "glare on the pads",
        },
    )
    assert response.status_code == 201, response.text
    body = response.json()
    assert body["disagrees"] is True
    assert body["disagreements"] == ["exposure_time", "light_intensity"]
    with service.session() as session:
        sample = session.get(Sample, body["sample_id"])
        assert sample is not None
        # Created as a candidate with its audit row, then routed to a reviewer: it disagrees.
        assert (sample.provenance, sample.parameters, sample.status) == (
            "feedback",
            used,
            "needs_review",
        )
        events = (
            session.query(SampleEvent).filter_by(sample_id=sample.id).order_by(SampleEvent.id).all()
        )
        assert (events[0].action, events[0].actor) == ("created", "cell")
        assert events[0].changes["status"] == [None, "candidate"]
        assert events[-1].changes["status"] == ["candidate", "needs_review"]

    detail = service.client.get(
        f"/v1/recommendations/{recommendation['recommendation_id']}",
        headers=service.headers("reviewer"),
    )
    assert detail.status_code == 200
    shown = detail.json()
    assert shown["parameters"] == recommendation["parameters"]
    assert shown["cell_id"] == "cell-07"
    assert [item["feedback_id"] for item in shown["feedback"]] == [body["feedback_id"]]
    assert shown["feedback"][0]["note"] == "glare on the pads"


def test_a_repeated_client_feedback_id_is_recorded_once(
    service: Service, recommendation: dict[str, Any]
) -> None:
    body = {
        "recommendation_id": recommendation["recommendation_id"],
        "parameters_used": advice_of(recommendation),
        "outcome": "ok",
        "client_feedback_id": "fb-1",
    }
    first = send(service, body)
    rows = (service.count(Feedback), service.count(Sample), service.count(SampleEvent))
    again = send(service, {**body, "outcome": "clipped"})
    assert first.status_code == again.status_code == 201
    assert again.json() == first.json()
    assert rows[:2] == (1, 1)
    assert (service.count(Feedback), service.count(Sample), service.count(SampleEvent)) == rows


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"exposure_time": 90}, "exposure_time"),
        ({"measurement_range_x": "eighth"}, "measurement_range_x"),
        ({"laser_power": 2}, "laser_power"),
    ],
)
def test_out_of_profile_feedback_is_422_naming_the_field_and_stores_nothing(
    service: Service, recommendation: dict[str, Any], change: dict[str, Any], field: str
) -> None:
    response = send(
        service,
        {
            "recommendation_id": recommendation["recommendation_id"],
            "parameters_used": {**advice_of(recommendation), **change},
            "outcome": "ok",
        },
    )
    assert response.status_code == 422
    error = response.json()["error"]
    assert (error["code"], error["field"]) == ("invalid_parameters", field)
    assert field in error["message"]
    assert (service.count(Feedback), service.count(Sample), service.count(SampleEvent)) == (0, 0, 0)


def test_a_missing_parameter_or_unknown_outcome_is_422(
    service: Service, recommendation: dict[str, Any]
) -> None:
    used = advice_of(recommendation)
    del used["cmos_dynamic_range"]
    base = {"recommendation_id": recommendation["recommendation_id"], "outcome": "ok"}
    missing = send(service, {**base, "parameters_used": used})
    assert missing.status_code == 422
    assert missing.json()["error"]["field"] == "cmos_dynamic_range"
    outcome = send(
        service, {**base, "parameters_used": advice_of(recommendation), "outcome": "meh"}
    )
    assert outcome.status_code == 422
    assert outcome.json()["error"]["field"] == "outcome"
    unknown = send(service, {**base, "parameters_used": advice_of(recommendation), "extra": 1})
    assert unknown.status_code == 422
    assert unknown.json()["error"]["field"] == "extra"
    assert service.count(Feedback) == 0


def test_feedback_on_an_unknown_recommendation_is_404(
    service: Service, recommendation: dict[str, Any]
) -> None:
    response = send(
        service,
        {
            "recommendation_id": "0" * 32,
            "parameters_used": advice_of(recommendation),
            "outcome": "ok",
        },
    )
    assert_error(response, 404, "not_found")
    assert service.count(Feedback) == 0


def test_unknown_recommendations_are_404_and_reviewers_may_not_send_feedback(
    service: Service, recommendation: dict[str, Any]
) -> None:
    missing = service.client.get("/v1/recommendations/nope", headers=service.headers("cell"))
    assert missing.status_code == 404
    assert set(missing.json()) == {"error"}
    body = {
        "recommendation_id": recommendation["recommendation_id"],
        "parameters_used": advice_of(recommendation),
        "outcome": "ok",
    }
    assert send(service, body, key="reviewer").status_code == 403
