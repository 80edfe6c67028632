import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest

from app.outage import OutageLog
from app.registry import ModelRegistry
from flywheel.review.store_checks import StoreChecker
from flywheel.store import versions
from flywheel.store.database import make_engine, session_factory, transaction, upgrade
from flywheel.store.models import RecommendationRecord
from scanhd.profile import SensorProfile
from tests.app.service.conftest import Artifact, Service, register
from tests.app.service.errors import assert_error
from tests.postgres import PostgresServer

FOLLOW_WINDOW_S = 5.0
LONG_POLL_S = 120.0
"""A follower's poll far longer than the window: only a notification wakes it in time."""
ANSWERS_WAIT_S = 60.0
"""How long the concurrent recommends may take to record their first answers."""


def activate(service: Service, version: str, key: str = "admin") -> Any:
    return service.client.post(f"/v1/models/{version}/activate", headers=service.headers(key))


def test_models_lists_every_version_with_the_active_one(
    service: Service, backend: str, model: Artifact, second_model: Artifact
) -> None:
    register(backend, second_model)
    response = service.client.get("/v1/models", headers=service.headers("reviewer"))
    assert response.status_code == 200
    body = response.json()
    assert set(body) == {"data", "count"}
    assert body["count"] == len(body["data"]) == 2
    by_version = {item["version"]: item for item in body["data"]}
    assert [item["version"] for item in body["data"]] == [second_model.version, model.version]
    assert by_version[model.version]["active"] is True
    assert by_version[second_model.version]["active"] is False
    assert by_version[second_model.version]["parent"] == model.version
    first = by_version[model.version]
    assert first["encoder_name"] == "lite"
    assert first["profile_name"] == model.manifest["profile"]["name"]
    assert first["samples"] == model.manifest["training"]["samples"]
    assert first["metrics"] == model.manifest["metrics"]
    assert "artifact" not in first


def test_an_admin_activates_a_version_and_it_serves_at_once(
    service: Service, backend: str, photo: bytes, second_model: Artifact
) -> None:
    register(backend, second_model)
    response = activate(service, second_model.version)
    assert response.status_code == 200, response.text
    assert response.json()["version"] == second_model.version
    assert response.json()["active"] is True
    assert service.recommend(photo).json()["model_version"] == second_model.version
    with service.session() as session:
        assert versions.active_version(session) == second_model.version


def test_only_admins_activate(service: Service, backend: str, second_model: Artifact) -> None:
    register(backend, second_model)
    for key in ("cell", "reviewer"):
        response = activate(service, second_model.version, key)
        assert_error(response, 403, "forbidden")
    assert service.state.registry.current.version != second_model.version


def test_activating_an_unknown_version_is_404(service: Service, model: Artifact) -> None:
    response = activate(service, "20990101-000000-deadbeef")
    assert response.status_code == 404
    assert service.state.registry.current.version == model.version


@pytest.mark.parametrize("damage", ["truncated", "damaged_array", "other_encoder", "other_profile"])
def test_a_version_that_does_not_load_is_409_and_the_old_one_keeps_serving(
    service: Service, backend: str, photo: bytes, model: Artifact, damage: str
) -> None:
    version = f"{model.version}-{damage}"
    renamed = model.variant(version=version)
    bad = {
        "truncated": Artifact(renamed.data[: len(renamed.data) // 2], renamed.manifest),
        "damaged_array": renamed.with_damaged_array(),
        "other_encoder": model.variant(version=version, encoder__fingerprint="lite:other"),
        "other_profile": model.variant(version=version, profile__name="another-sensor"),
    }[damage]
    register(backend, bad)
    response = activate(service, version)
    assert_error(response, 409, "model_rejected")
    assert service.recommend(photo).json()["model_version"] == model.version
    with service.session() as session:
        assert versions.active_version(session) == model.version
    models = service.client.get("/v1/models", headers=service.headers("admin")).json()
    assert [item["version"] for item in models["data"] if item["active"]] == [model.version]


def test_concurrent_recommends_during_an_activation_all_succeed(
    service: Service, backend: str, photo: bytes, model: Artifact, second_model: Artifact
) -> None:
    register(backend, second_model)
    activated = threading.Event()

    def recommend_until_activated(_: int) -> list[dict[str, Any]]:
        answers = []
        for _ in range(200):
            response = service.recommend(photo)
            assert response.status_code == 200, response.text
            answers.append(response.json())
            if activated.is_set() and len(answers) >= 3:
                break
        return answers

    with ThreadPoolExecutor(4) as pool:
        futures = [pool.submit(recommend_until_activated, index) for index in range(4)]
        deadline = time.monotonic() + ANSWERS_WAIT_S
        while service.count(RecommendationRecord) < 4:
            # A failed recommend ends its thread: say why rather than wait for answers.
            for future in futures:
                if future.done():
                    future.result()
            assert time.monotonic() < deadline, "four answers not recorded in time"
            time.sleep(0.01)
        assert activate(service, second_model.version).status_code == 200
        activated.set()
        answers = [answer for future in futures for answer in future.result()]
    served = {answer["model_version"] for answer in answers}
    assert served == {model.version, second_model.version}
    with service.session() as session:
        for answer in answers:
            record = session.get(RecommendationRecord, answer["recommendation_id"])
            assert record is not None and record.model_version == answer["model_version"]
    assert service.recommend(photo).json()["model_version"] == second_model.version


def test_a_follower_worker_picks_up_an_activation_within_5_s(
    service: Service, backend: str, second_model: Artifact, model: Artifact
) -> None:
    register(backend, second_model)
    engine = make_engine(backend)
    follower = ModelRegistry(
        session_factory(engine),
        service.state.encoder.fingerprint(),
        service.state.profile,
        service.state.outage,
    )
    try:
        follower.sync()
        assert follower.current.version == model.version
        follower.follow(0.2)
        assert activate(service, second_model.version).status_code == 200
        deadline = time.monotonic() + FOLLOW_WINDOW_S
        while follower.current.version != second_model.version and time.monotonic() < deadline:
            time.sleep(0.05)
        assert follower.current.version == second_model.version
    finally:
        follower.stop()
        engine.dispose()


def test_on_postgresql_an_activation_wakes_a_follower_long_before_its_poll(
    postgres: PostgresServer, model: Artifact, second_model: Artifact, profile: SensorProfile
) -> None:
    url = postgres.create_database()
    upgrade(url)
    register(url, model, second_model, active=model.version)
    engine = make_engine(url)
    follower = ModelRegistry(
        session_factory(engine),
        model.manifest["encoder"]["fingerprint"],
        profile,
        OutageLog(60),
    )
    try:
        follower.sync()
        follower.follow(LONG_POLL_S)
        with transaction(session_factory(engine)) as session:
            versions.set_active(session, second_model.version, "another replica")
        deadline = time.monotonic() + FOLLOW_WINDOW_S
        while follower.current.version != second_model.version and time.monotonic() < deadline:
            time.sleep(0.05)
        assert follower.current.version == second_model.version
    finally:
        follower.stop()
        engine.dispose()


def activate_elsewhere(backend: str, service: Service, version: str) -> None:
    """Activate ``version`` as another replica would, then give ``service`` the follow window
    to serve it."""
    engine = make_engine(backend)
    try:
        with transaction(session_factory(engine)) as session:
            versions.set_active(session, version, "another replica")
    finally:
        engine.dispose()
    deadline = time.monotonic() + FOLLOW_WINDOW_S
    while service.state.registry.current.version != version and time.monotonic() < deadline:
        time.sleep(0.05)


def test_the_service_follows_an_activation_made_elsewhere(
    backend: str, tmp_path: Path, model: Artifact, second_model: Artifact, photo: bytes
) -> None:
    from tests.app.service.conftest import role_keys, running

    register(backend, model, second_model, active=model.version)
    with running(backend, tmp_path, role_keys(backend), model_poll_seconds=0.2) as service:
        activate_elsewhere(backend, service, second_model.version)
        assert service.recommend(photo).json()["model_version"] == second_model.version


def test_a_model_activated_while_a_checks_reference_loads_is_served_without_waiting_for_it(
    backend: str,
    tmp_path: Path,
    model: Artifact,
    second_model: Artifact,
    photo: bytes,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A new checks reference of the default world (60 MB) took a web worker 2 s to load; a
    model promoted meanwhile was served only after it while one thread followed both."""
    from tests.app.service.conftest import role_keys, running

    slow, loading, loaded = threading.Event(), threading.Event(), threading.Event()
    read_reference = StoreChecker.sync

    def sync(checker: StoreChecker) -> None:
        if not slow.is_set():
            read_reference(checker)
            return
        loading.set()  # a reference as slow to read as the test needs: until it ends
        loaded.wait(ANSWERS_WAIT_S)

    monkeypatch.setattr(StoreChecker, "sync", sync)
    register(backend, model, second_model, active=model.version)
    with running(backend, tmp_path, role_keys(backend), model_poll_seconds=0.2) as service:
        try:
            slow.set()
            assert loading.wait(FOLLOW_WINDOW_S), "the reference follower did not look"
            activate_elsewhere(backend, service, second_model.version)
            assert not loaded.is_set()
            assert service.recommend(photo).json()["model_version"] == second_model.version
        finally:
            loaded.set()
