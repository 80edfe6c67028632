import base64
import hashlib
from pathlib import Path

import numpy as np

from flywheel.store.models import Photo, RecommendationRecord
from scanhd.images import decode_image
from scanhd.profile import SensorProfile
from tests.app.service.conftest import Service

INSTRUCTION = "check the solder joints up close"


def assert_recommendation_shape(body: dict[str, object], profile: SensorProfile) -> None:
    assert set(body) == {
        "recommendation_id",
        "model_version",
        "parameters",
        "review_recommended",
        "latency_ms",
    }
    parameters = body["parameters"]
    assert isinstance(parameters, dict)
    assert tuple(parameters) == tuple(profile.names)
    for spec in profile.parameters:
        choice = parameters[spec.name]
        assert choice["value"] in spec.levels
        assert set(choice["scores"]) == {str(level) for level in spec.levels}
        # The answer is the configuration of the largest score: another level of a parameter
        # scores no more, so every margin is at least 0.
        assert choice["margin"] >= 0
    assert isinstance(body["review_recommended"], bool)
    assert isinstance(body["latency_ms"], float) and body["latency_ms"] > 0


def test_multipart_recommend_answers_with_the_active_model(
    service: Service, photo: bytes, profile: SensorProfile, model: object
) -> None:
    response = service.recommend(photo, INSTRUCTION, cell_id="cell-07")
    assert response.status_code == 200, response.text
    body = response.json()
    assert_recommendation_shape(body, profile)
    assert body["model_version"] == service.state.registry.current.version
    assert "decode;dur=" in response.headers["server-timing"]


def test_the_answer_is_the_core_recommenders_answer(service: Service, photo: bytes) -> None:
    body = service.recommend(photo, INSTRUCTION).json()
    state = service.state
    expected = state.registry.current.recommender.recommend(
        state.encoder.encode_images([decode_image(photo)]),
        state.encoder.encode_texts([INSTRUCTION]),
    )[0].to_json(state.registry.current.version)
    assert {name: choice["value"] for name, choice in body["parameters"].items()} == {
        name: choice["value"] for name, choice in expected["parameters"].items()
    }
    for name, choice in body["parameters"].items():
        expected_scores = expected["parameters"][name]["scores"]
        assert np.allclose(
            list(choice["scores"].values()), list(expected_scores.values()), atol=1e-5
        )
    assert body["review_recommended"] == expected["review_recommended"]


def test_json_with_base64_gives_the_same_answer_as_multipart(
    service: Service, photo: bytes
) -> None:
    form = service.recommend(photo, INSTRUCTION).json()
    response = service.client.post(
        "/v1/recommend",
        json={"image_base64": base64.b64encode(photo).decode(), "instruction": INSTRUCTION},
        headers=service.headers("cell"),
    )
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["recommendation_id"] != form["recommendation_id"]
    assert body["parameters"] == form["parameters"]


def test_every_recommendation_is_stored_with_its_photo_by_content(
    service: Service, photo: bytes
) -> None:
    body = service.recommend(photo, f"  {INSTRUCTION}  ", cell_id="cell-07").json()
    sha256 = hashlib.sha256(photo).hexdigest()
    with service.session() as session:
        record = session.get(RecommendationRecord, body["recommendation_id"])
        assert record is not None
        assert record.photo_sha256 == sha256
        assert record.instruction == INSTRUCTION
        assert record.cell_id == "cell-07"
        assert record.model_version == body["model_version"]
        assert record.parameters == body["parameters"]
        assert record.review_recommended == body["review_recommended"]
        assert record.latency_ms == body["latency_ms"]
        stored = session.get(Photo, sha256)
        assert stored is not None
        assert (stored.media_type, stored.width, stored.height) == ("image/jpeg", 640, 480)
        assert service.state.photos.read(session, sha256) == (photo, "image/jpeg")
    assert service.stored_photos() == [sha256]


def test_the_same_photo_twice_is_two_records_and_one_file(service: Service, photo: bytes) -> None:
    first = service.recommend(photo).json()
    second = service.recommend(photo).json()
    assert first["recommendation_id"] != second["recommendation_id"]
    assert service.count(RecommendationRecord) == 2
    assert service.count(Photo) == 1
    assert len(service.stored_photos()) == 1


def test_a_repeated_client_request_id_returns_the_first_answer(
    service: Service, photo: bytes, world_photos: list[Path]
) -> None:
    first = service.recommend(photo, client_request_id="job-1", cell_id="cell-07")
    # A retry: even with another photo and instruction, the first answer comes back.
    again = service.recommend(
        world_photos[3].read_bytes(),
        "scan the whole housing",
        client_request_id="job-1",
        cell_id="cell-07",
    )
    assert again.status_code == 200
    assert again.json() == first.json()
    assert again.headers["idempotent-replayed"] == "true"
    assert "idempotent-replayed" not in first.headers
    assert service.count(RecommendationRecord) == 1
    assert len(service.stored_photos()) == 1


def test_client_request_ids_are_scoped_per_cell_and_key(service: Service, photo: bytes) -> None:
    ids = {
        service.recommend(photo, client_request_id="job-1", cell_id="cell-07").json()[
            "recommendation_id"
        ],
        service.recommend(photo, client_request_id="job-1", cell_id="cell-08").json()[
            "recommendation_id"
        ],
        service.recommend(photo, client_request_id="job-1").json()["recommendation_id"],
        service.recommend(photo, client_request_id="job-1", cell_id="cell-07", key="cell-b").json()[
            "recommendation_id"
        ],
    }
    assert len(ids) == 4
    assert service.count(RecommendationRecord) == 4


def test_without_a_client_request_id_every_request_is_recorded(
    service: Service, photo: bytes
) -> None:
    for _ in range(3):
        service.recommend(photo, cell_id="cell-07")
    assert service.count(RecommendationRecord) == 3
