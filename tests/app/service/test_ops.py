import base64
import json
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from prometheus_client.parser import text_string_to_metric_families

from app.main import create_app
from app.settings import Settings
from flywheel.errors import DatabaseNotReadyError
from flywheel.store.database import UPGRADE_HINT, upgrade
from flywheel.store.models import Sample
from tests.app.service.conftest import Artifact, Service, register, role_keys, running
from tests.app.service.errors import assert_error
from tests.postgres import PostgresServer, running_server

RECOVERY_WINDOW_S = 10.0


def samples_of(text: str, name: str) -> dict[tuple[tuple[str, str], ...], float]:
    values = {}
    for family in text_string_to_metric_families(text):
        for sample in family.samples:
            if sample.name == name:
                values[tuple(sorted(sample.labels.items()))] = sample.value
    return values


def test_healthz_and_readyz_answer_when_serving(service: Service, model: Artifact) -> None:
    assert service.client.get("/healthz").json() == {"status": "ok"}
    ready = service.client.get("/readyz")
    assert ready.status_code == 200
    assert ready.json() == {"status": "ready", "model_version": model.version}


def test_without_an_active_model_readyz_is_503_and_recommend_too(
    backend: str, tmp_path: Path, photo: bytes
) -> None:
    with running(backend, tmp_path, role_keys(backend)) as service:
        assert service.client.get("/healthz").status_code == 200
        assert_error(service.client.get("/readyz"), 503, "model_unavailable")
        assert_error(service.recommend(photo), 503, "model_unavailable")
        assert service.stored_photos() == []


def test_metrics_count_requests_recommendations_and_the_queue(
    service: Service, photo: bytes, model: Artifact
) -> None:
    before = service.client.get("/metrics").text
    service.recommend(photo)
    service.recommend(photo)
    service.recommend(b"not an image")
    service.client.get("/v1/models")
    response = service.client.get("/metrics")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/plain")
    after = response.text

    def delta(name: str, **labels: str) -> float:
        key = tuple(sorted(labels.items()))
        return samples_of(after, name).get(key, 0.0) - samples_of(before, name).get(key, 0.0)

    requests = "scanhd_http_requests_total"
    assert delta(requests, route="/v1/recommend", method="POST", status="200") == 2
    assert delta(requests, route="/v1/recommend", method="POST", status="415") == 1
    assert delta(requests, route="/v1/models", method="GET", status="401") == 1
    assert delta("scanhd_recommendations_total", model_version=model.version) == 2
    latency = "scanhd_http_request_duration_seconds_count"
    assert delta(latency, route="/v1/recommend", method="POST") == 3
    with service.session() as session:
        queued = session.query(Sample).filter(Sample.status.in_(["candidate", "needs_review"]))
        expected = queued.count()
    depth = samples_of(after, "scanhd_review_queue_depth")
    assert depth, "the review-queue depth is exported"
    assert sum(depth.values()) >= expected


def test_the_app_refuses_a_database_not_at_head(blank_database: str, tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path, database_url=blank_database))
    with pytest.raises(DatabaseNotReadyError, match=UPGRADE_HINT), TestClient(app):
        pass
    upgrade(blank_database)
    with TestClient(create_app(Settings(data_dir=tmp_path, database_url=blank_database))) as client:
        assert client.get("/healthz").status_code == 200


@pytest.fixture
def own_postgres(postgres_binaries: Path) -> Iterator[PostgresServer]:
    """A PostgreSQL server of this test's own, to stop and start."""
    with running_server(postgres_binaries) as server:
        yield server


def test_a_database_that_goes_down_gives_503_and_the_service_recovers(
    own_postgres: PostgresServer, tmp_path: Path, model: Artifact, photo: bytes
) -> None:
    url = own_postgres.create_database()
    upgrade(url)
    register(url, model, active=model.version)
    with running(url, tmp_path, role_keys(url)) as service:
        assert service.client.get("/readyz").status_code == 200
        own_postgres.stop()
        assert_error(service.client.get("/readyz"), 503, "database_unavailable")
        down = service.recommend(photo)
        assert_error(down, 503, "database_unavailable")
        assert down.headers["retry-after"] == "1"
        own_postgres.start()
        deadline = time.monotonic() + RECOVERY_WINDOW_S
        while service.client.get("/readyz").status_code != 200 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert service.client.get("/readyz").status_code == 200
        assert service.recommend(photo).status_code == 200


def test_log_lines_are_json_with_a_request_id_and_no_secrets(
    backend: str, tmp_path: Path, model: Artifact, photo: bytes, capsys: pytest.CaptureFixture[str]
) -> None:
    register(backend, model, active=model.version)
    keys = role_keys(backend)
    with running(backend, tmp_path, keys) as service:
        capsys.readouterr()
        ok = service.recommend(photo)
        bad = service.client.post(
            "/v1/recommend",
            json={"image_base64": base64.b64encode(photo).decode(), "instruction": "!!"},
            headers={**service.headers("cell"), "X-Request-ID": "cell-7-req-42"},
        )
        service.client.get("/v1/models", headers={"X-API-Key": keys["admin"] + "tampered"})
    assert ok.status_code == 200 and bad.status_code == 422
    assert bad.headers["x-request-id"] == "cell-7-req-42"
    err = capsys.readouterr().err
    lines = [json.loads(line) for line in err.splitlines() if line.startswith("{")]
    requests = [line for line in lines if line["logger"] == "scanhd.access"]
    assert len(requests) == 3
    assert all(len(line["request_id"]) >= 8 for line in requests)
    assert requests[0]["request_id"] == ok.headers["x-request-id"]
    assert requests[1]["request_id"] == "cell-7-req-42"
    assert [line["status"] for line in requests] == [200, 422, 401]
    for plain in keys.values():
        assert plain not in err
        assert plain.split("_", 2)[2] not in err
    assert base64.b64encode(photo[:300]).decode()[:200] not in err
    assert photo[100:160].decode("latin-1") not in err


def test_unknown_routes_and_methods_answer_with_the_error_body(service: Service) -> None:
    assert_error(service.client.get("/v1/nothing-here"), 404, "not_found")
    wrong_method = service.client.get("/v1/recommend", headers=service.headers("cell"))
    assert wrong_method.status_code == 405
    assert set(wrong_method.json()["error"]) >= {"code", "message"}
