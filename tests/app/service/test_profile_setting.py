"""``SCANHD_PROFILE``: another sensor through the HTTP API, with a model trained on its profile,
and through the commands.

The line scanner (``tests/app/profiles/line-scanner.json``) has four parameters with other names
and levels; ``exposure_time`` is one of them, with levels the default profile does not have.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import select

from app.cli.main import main
from app.main import create_app
from app.settings import Settings
from flywheel.store.database import make_engine, session_factory
from flywheel.store.models import Feedback, Sample
from scanhd import artifact
from scanhd.profile import load_profile
from tests.app.conftest import LINE_SCANNER
from tests.app.service.conftest import Artifact, Service, register, role_keys, running

DEFAULT_CONFIGURATION = {
    "sampling_frequency": 500,
    "measurement_range_x": "half",
    "exposure_time": 120,
    "cmos_dynamic_range": 5,
    "light_intensity": "normal",
}
LINE_SCANNER_CONFIGURATION = {
    "line_rate": 800,
    "field_of_view": "narrow",
    "exposure_time": 90,
    "laser_power": "medium",
}


@pytest.fixture
def line_service(backend: str, tmp_path: Path, line_scanner_model: Path) -> Iterator[Service]:
    data = line_scanner_model.read_bytes()
    model = Artifact(data, artifact.load(data, profile=load_profile(LINE_SCANNER)).manifest)
    register(backend, model, active=model.version)
    with running(backend, tmp_path / "data", role_keys(backend), profile=str(LINE_SCANNER)) as s:
        yield s


def test_the_openapi_document_shows_the_configured_profile() -> None:
    document = create_app(Settings(data_dir=Path("unused"), profile=str(LINE_SCANNER))).openapi()
    schemas = document["components"]["schemas"]
    parameters = schemas["ScannerParameters"]
    assert {name: field["enum"] for name, field in parameters["properties"].items()} == {
        "line_rate": [200, 800, 3200],
        "field_of_view": ["wide", "narrow"],
        "exposure_time": [30, 90, 270, 810],
        "laser_power": ["low", "medium", "high"],
    }
    assert parameters["required"] == list(LINE_SCANNER_CONFIGURATION)
    assert parameters["examples"] == [
        {"line_rate": 800, "field_of_view": "narrow", "exposure_time": 270, "laser_power": "medium"}
    ]
    reference = {"$ref": "#/components/schemas/ScannerParameters"}
    assert schemas["FeedbackCreate"]["properties"]["parameters_used"].items() >= reference.items()
    assert reference in schemas["VerdictCreate"]["properties"]["parameters"]["anyOf"]
    answer = document["components"]["examples"]["Recommendation"]["value"]
    assert list(answer["parameters"]) == list(LINE_SCANNER_CONFIGURATION)


def test_the_default_profile_documents_its_own_levels() -> None:
    document = create_app(Settings(data_dir=Path("unused"))).openapi()
    properties = document["components"]["schemas"]["ScannerParameters"]["properties"]
    assert {name: field["enum"] for name, field in properties.items()} == {
        spec.name: list(spec.levels) for spec in load_profile().parameters
    }


def test_answers_come_from_the_configured_profile(line_service: Service, photo: bytes) -> None:
    response = line_service.recommend(photo, "scan the whole board")
    assert response.status_code == 200, response.text
    answer = response.json()["parameters"]
    profile = load_profile(LINE_SCANNER)
    assert list(answer) == list(profile.names)
    for spec in profile.parameters:
        assert answer[spec.name]["value"] in spec.levels
        assert set(answer[spec.name]["scores"]) == set(spec.keys)


def test_feedback_validates_against_the_configured_profile(
    line_service: Service, photo: bytes
) -> None:
    recommendation = line_service.recommend(photo).json()["recommendation_id"]

    def feedback(parameters: dict[str, Any]) -> Any:
        body = {"recommendation_id": recommendation, "parameters_used": parameters, "outcome": "ok"}
        return line_service.client.post(
            "/v1/feedback", json=body, headers=line_service.headers("cell")
        )

    # 120 us is a level of the default profile, not of the line scanner.
    refused = feedback({**LINE_SCANNER_CONFIGURATION, "exposure_time": 120})
    assert refused.status_code == 422, refused.text
    error = refused.json()["error"]
    assert error["code"] == "invalid_parameters" and error["field"] == "exposure_time"
    assert "[30, 90, 270, 810]" in error["message"]
    # The default profile's configuration names a parameter the line scanner does not have.
    unknown = feedback(DEFAULT_CONFIGURATION).json()["error"]
    assert unknown["field"] == "cmos_dynamic_range"
    # 810 us is a level, but does not fit in a line at 3200 Hz: the profile's own rule.
    too_long = feedback({**LINE_SCANNER_CONFIGURATION, "line_rate": 3200, "exposure_time": 810})
    assert too_long.status_code == 422 and too_long.json()["error"]["field"] == "exposure_time"
    assert line_service.count(Feedback) == 0

    accepted = feedback(LINE_SCANNER_CONFIGURATION)
    assert accepted.status_code == 201, accepted.text
    assert accepted.json()["parameters_used"] == LINE_SCANNER_CONFIGURATION
    assert line_service.count(Feedback) == 1


@pytest.mark.parametrize(
    ("value", "problem"),
    [
        ("no-such-sensor", "no bundled profile of that name (bundled: keyence-ljx8200)"),
        ("missing.json", "cannot be read: No such file or directory"),
        ("broken.json", "needs at least two levels"),
    ],
)
def test_an_unusable_profile_stops_the_start_with_one_line(
    value: str,
    problem: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    text = LINE_SCANNER.read_text(encoding="utf-8").replace("[200, 800, 3200]", "[200]")
    (tmp_path / "broken.json").write_text(text, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SCANHD_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("SCANHD_PROFILE", value)
    assert main(["serve", "--quiet"]) == 1
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"scanhd: error: SCANHD_PROFILE={value}: field '")
    assert problem in lines[0]
    assert not (tmp_path / "data").exists()  # stopped before migrating anything


def test_the_commands_follow_the_configured_profile(
    backend: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("SCANHD_DATABASE_URL", backend)
    monkeypatch.setenv("SCANHD_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("SCANHD_PROFILE", str(LINE_SCANNER))
    config = tmp_path / "config.xml"
    arguments = ["--out", str(tmp_path / "tasks.json"), "--config", str(config)]
    assert main(["labelstudio", "export", *arguments]) == 0
    labelling = config.read_text(encoding="utf-8")
    assert all(name in labelling for name in LINE_SCANNER_CONFIGURATION)
    assert "cmos_dynamic_range" not in labelling


def test_import_reads_a_data_directory_in_the_configured_profile(
    backend: str, tmp_path: Path, line_scanner_world: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    two_keys = tmp_path / "two-keys"
    two_keys.mkdir()
    (two_keys / "images").symlink_to(line_scanner_world / "images")
    lines = (line_scanner_world / "manifest.jsonl").read_text(encoding="utf-8").splitlines()
    (two_keys / "manifest.jsonl").write_text("\n".join(lines[:54]) + "\n", encoding="utf-8")
    monkeypatch.setenv("SCANHD_DATABASE_URL", backend)
    monkeypatch.setenv("SCANHD_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("SCANHD_PROFILE", str(LINE_SCANNER))
    assert main(["import", "--data", str(two_keys), "--quiet"]) == 0
    engine = make_engine(backend)
    with session_factory(engine)() as session:
        stored = [row.parameters for row in session.scalars(select(Sample))]
    engine.dispose()
    assert len(stored) == 54
    assert all(list(parameters) == list(LINE_SCANNER_CONFIGURATION) for parameters in stored)
