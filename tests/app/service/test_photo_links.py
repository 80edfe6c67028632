"""Signed photo links (what a Label Studio page loads without an API key) and CORS for the
configured Label Studio origins, on the photo route only."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path

import pytest

from app.middleware.observability import JsonFormatter
from flywheel.store import samples
from flywheel.store.database import make_engine, session_factory, transaction
from flywheel.store.models import utc_now
from flywheel.store.photo_links import PhotoSigner
from tests.app.service.conftest import Artifact, Service, register, role_keys, running

LABEL_STUDIO = "https://ls.plant:8080"
WEEK = timedelta(days=7)


@pytest.fixture
def service(backend: str, tmp_path: Path, model: Artifact) -> Iterator[Service]:
    register(backend, model, active=model.version)
    with running(
        backend, tmp_path / "data", role_keys(backend), labelstudio_origins=f"{LABEL_STUDIO}/"
    ) as started:
        yield started


@pytest.fixture
def sample_id(service: Service, photo: bytes) -> str:
    with service.session() as session, session.begin():
        row = samples.add_sample(
            session,
            samples.SampleInput(
                instruction="check the solder joints up close",
                photo_sha256=service.state.photos.put(session, photo),
                parameters={"exposure_time": 60},
                provenance="import",
            ),
            actor="test",
            reason="test sample",
        )
        return row.id


def exported_signer(url: str) -> PhotoSigner:
    """The signer ``scanhd labelstudio export`` uses: its own process, the shared database."""
    engine = make_engine(url)
    try:
        with transaction(session_factory(engine)) as session:
            return PhotoSigner.for_service(session, None)
    finally:
        engine.dispose()


def photo_path(sample_id: str, query: str) -> str:
    return f"/v1/samples/{sample_id}/photo?{query}"


@pytest.fixture
def logged() -> Iterator[list[str]]:
    """Every line the service logs while the test runs (the test's own HTTP client, which
    logs the URLs it asks for, is not the service)."""
    lines: list[str] = []

    class Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if not record.name.startswith("httpx"):
                lines.append(JsonFormatter().format(record))

    handler = Collect(logging.DEBUG)
    loggers = [logging.getLogger(), logging.getLogger("scanhd"), logging.getLogger("uvicorn")]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.addHandler(handler)
        logger.setLevel(logging.DEBUG)
    yield lines
    for logger, level in zip(loggers, levels, strict=True):
        logger.removeHandler(handler)
        logger.setLevel(level)


def test_a_signed_link_loads_the_photo_without_an_api_key(
    backend: str, service: Service, sample_id: str, photo: bytes
) -> None:
    query = exported_signer(backend).query(sample_id, WEEK)

    answer = service.client.get(photo_path(sample_id, query))

    assert answer.status_code == 200
    assert answer.content == photo
    # Without a link the route still wants a reviewer's key.
    assert service.client.get(f"/v1/samples/{sample_id}/photo").status_code == 401
    keyed = service.client.get(f"/v1/samples/{sample_id}/photo", headers=service.headers("cell"))
    assert keyed.status_code == 403


def test_an_expired_or_forged_link_is_403_and_never_logged(
    backend: str, service: Service, sample_id: str, logged: list[str]
) -> None:
    signer = exported_signer(backend)
    genuine = signer.query(sample_id, WEEK)
    expires, signature = (part.split("=")[1] for part in genuine.split("&"))
    faults = {
        "expired": signer.query(sample_id, WEEK, now=utc_now() - WEEK - timedelta(seconds=1)),
        "forged": f"expires={expires}&signature={signature[::-1]}",
        "another sample's": signer.query("f" * 32, WEEK),
        "another secret's": PhotoSigner(b"not the service's").query(sample_id, WEEK),
        "half a link": f"signature={signature}",
    }
    for fault, query in faults.items():
        answer = service.client.get(photo_path(sample_id, query))

        assert answer.status_code == 403, fault
        error = answer.json()["error"]
        assert error["code"] == "forbidden", fault
        assert "link" in error["message"], fault
    assert len(logged) >= len(faults), "every request was logged"
    signatures = [query.rsplit("signature=", 1)[1] for query in faults.values()]
    leaked = [line for line in logged if "signature" in line or any(s in line for s in signatures)]
    assert not leaked


def test_label_studio_origins_may_load_photos_and_no_other_origin_may(
    backend: str, service: Service, sample_id: str
) -> None:
    path = photo_path(sample_id, exported_signer(backend).query(sample_id, WEEK))

    def preflight(origin: str, target: str = path) -> dict[str, str]:
        answer = service.client.options(
            target, headers={"Origin": origin, "Access-Control-Request-Method": "GET"}
        )
        return {"status": str(answer.status_code), **answer.headers}

    allowed = preflight(LABEL_STUDIO)
    assert allowed["status"] == "200"
    assert allowed["access-control-allow-origin"] == LABEL_STUDIO
    assert "GET" in allowed["access-control-allow-methods"]

    other = preflight("https://elsewhere.example")
    assert other["status"] == "400"
    assert "access-control-allow-origin" not in other
    refusal = service.client.options(
        path,
        headers={"Origin": "https://elsewhere.example", "Access-Control-Request-Method": "GET"},
    )
    assert refusal.json()["error"]["code"] == "cors_refused"

    loaded = service.client.get(path, headers={"Origin": LABEL_STUDIO})
    assert loaded.status_code == 200
    assert loaded.headers["access-control-allow-origin"] == LABEL_STUDIO
    refused = service.client.get(path, headers={"Origin": "https://elsewhere.example"})
    assert "access-control-allow-origin" not in refused.headers

    # The rest of the API answers no browser of another origin, Label Studio's included.
    api = preflight(LABEL_STUDIO, "/v1/samples")
    assert "access-control-allow-origin" not in api
