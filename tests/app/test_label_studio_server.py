"""The review queue through a real Label Studio server and its browser page.

ScanHD serves on a loopback port with Label Studio's origin allowed; ``scanhd labelstudio
export`` writes the config and tasks, which go into a Label Studio project through its REST API;
headless Chromium signed in to Label Studio shows a task with its photo loaded (through the
signed link, without an API key) and the model's choices pre-filled; annotations posted
through the API come back in Label Studio's JSON export, and ``scanhd labelstudio import``
applies them as verdicts in the store.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest
import uvicorn
from selenium.webdriver.common.by import By
from selenium.webdriver.remote.webdriver import WebDriver
from selenium.webdriver.support.ui import WebDriverWait
from sqlalchemy import select

from app.cli.main import main
from app.main import create_app
from app.settings import Settings
from flywheel.store.database import make_engine, session_factory, sqlite_url, upgrade
from flywheel.store.models import Sample, Verdict
from tests.app.service.conftest import Artifact, register, role_keys
from tests.app.service.conftest import model as model
from tests.app.service.conftest import world_photos as world_photos
from tests.app.web.conftest import browser, queue_saturated_scan
from tests.label_studio import LabelStudio, label_studio_program, running_label_studio

browser = browser
# Label Studio may take 240 s to start, ScanHD 120 s, an export 120 s more.
pytestmark = [pytest.mark.slow, pytest.mark.timeout(1200)]

QUEUED_SCANS = 3


@dataclass(frozen=True)
class Scanhd:
    url: str
    database_url: str
    data_dir: Path
    keys: dict[str, str]
    sample_ids: list[str]


@pytest.fixture(scope="module")
def label_studio(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabelStudio]:
    label_studio_program()  # skip before anything else starts when it is not installed
    with running_label_studio(tmp_path_factory.mktemp("label-studio")) as server:
        yield server


@pytest.fixture(scope="module")
def scanhd(
    tmp_path_factory: pytest.TempPathFactory,
    model: Artifact,
    world_photos: list[Path],
    label_studio: LabelStudio,
) -> Iterator[Scanhd]:
    """The service on SQLite under uvicorn, Label Studio's origin allowed, three scans queued."""
    root = tmp_path_factory.mktemp("scanhd")
    url = sqlite_url(root / "scanhd.db")
    upgrade(url)
    register(url, model, active=model.version)
    keys = role_keys(url)
    settings = Settings(
        data_dir=root / "data",
        database_url=url,
        retrain_after_samples=0,
        labelstudio_origins=label_studio.url,
    )
    server = uvicorn.Server(uvicorn.Config(create_app(settings), log_level="warning"))
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 120
        while not server.started:
            assert thread.is_alive() and time.monotonic() < deadline, "ScanHD did not start"
            time.sleep(0.1)
        host, port = sock.getsockname()
        service = Scanhd(f"http://{host}:{port}", url, root / "data", keys, [])
        with httpx.Client(base_url=service.url, timeout=60) as client:
            for photo in world_photos[:QUEUED_SCANS]:
                service.sample_ids.append(
                    queue_saturated_scan(client, keys["cell"], photo.read_bytes())
                )
        yield service
    finally:
        server.should_exit = True
        thread.join(timeout=60)
        sock.close()


@dataclass(frozen=True)
class Project:
    id: int
    tasks: list[dict[str, Any]]
    """Label Studio's tasks, each with its ScanHD ``data`` and its ``predictions``."""


@pytest.fixture(scope="module")
def project(
    scanhd: Scanhd,
    label_studio: LabelStudio,
    tmp_path_factory: pytest.TempPathFactory,
) -> Project:
    """ScanHD's export imported into a new Label Studio project made from its config."""
    out = tmp_path_factory.mktemp("export")
    with pytest.MonkeyPatch.context() as env:
        env.setenv("SCANHD_DATABASE_URL", scanhd.database_url)
        env.setenv("SCANHD_DATA_DIR", str(scanhd.data_dir))
        exported = main(
            [
                "labelstudio",
                "export",
                "--out",
                str(out / "tasks.json"),
                "--config",
                str(out / "config.xml"),
                "--photos-url-prefix",
                scanhd.url,
            ]
        )
    assert exported == 0
    tasks = json.loads((out / "tasks.json").read_text())
    versions = {prediction["model_version"] for task in tasks for prediction in task["predictions"]}
    assert len(versions) == 1, versions
    with label_studio.client() as client:
        created = client.post(
            "/api/projects",
            json={
                "title": "ScanHD review",
                "label_config": (out / "config.xml").read_text(),
                "model_version": versions.pop(),
                "show_collab_predictions": True,
            },
        )
        assert created.status_code == 201, created.text
        project_id = created.json()["id"]
        imported = client.post(f"/api/projects/{project_id}/import", json=tasks)
        assert imported.status_code == 201, imported.text
        assert imported.json()["task_count"] == len(tasks)
        listed = client.get("/api/tasks", params={"project": project_id, "page_size": 100})
        assert listed.status_code == 200, listed.text
        stored = [client.get(f"/api/tasks/{task['id']}").json() for task in listed.json()["tasks"]]
    assert {task["data"]["item_id"] for task in stored} == {
        task["data"]["item_id"] for task in tasks
    }
    return Project(project_id, stored)


def _sign_in(driver: WebDriver, label_studio: LabelStudio) -> None:
    driver.get(f"{label_studio.url}/user/login/")
    driver.find_element(By.NAME, "email").send_keys(label_studio.email)
    driver.find_element(By.NAME, "password").send_keys(label_studio.password)
    driver.find_element(By.CSS_SELECTOR, "button[type=submit], input[type=submit]").click()
    WebDriverWait(driver, 60).until(lambda page: "/user/login" not in page.current_url)


def test_a_task_shows_its_photo_and_the_models_choices_in_label_studios_page(
    browser: WebDriver, label_studio: LabelStudio, project: Project, scanhd: Scanhd
) -> None:
    _sign_in(browser, label_studio)
    task = project.tasks[0]
    browser.get(f"{label_studio.url}/projects/{project.id}/data?task={task['id']}")

    def photo_loaded(page: WebDriver) -> bool:
        loaded = page.execute_script(
            "return Array.from(document.images).some("
            "i => i.src.startsWith(arguments[0]) && i.complete && i.naturalWidth > 0)",
            scanhd.url,
        )
        return bool(loaded)

    WebDriverWait(browser, 90).until(photo_loaded)
    # The prediction's choices are shown selected: one level of each of the five parameters.
    # Each choice is a checkbox in a label that reads its value and its hotkey, "500[2]".
    checked = browser.execute_script(
        "return Array.from(document.querySelectorAll('label.lsf-choice__checkbox'))"
        ".filter(label => label.querySelector('input:checked'))"
        ".map(label => label.innerText.trim().replace(/\\[[^\\]]*\\]$/, ''))"
    )
    predicted = [result["value"]["choices"][0] for result in _prediction(task)]
    assert len(predicted) == 5, task["predictions"]
    assert sorted(checked) == sorted(predicted)


def _prediction(task: dict[str, Any]) -> list[dict[str, Any]]:
    """The choices of the task's one prediction, as an annotation's results."""
    [prediction] = task["predictions"]
    return [
        {key: result[key] for key in ("from_name", "to_name", "type", "value")}
        for result in prediction["result"]
        if result["type"] == "choices"
    ]


def _changed(task: dict[str, Any], changes: dict[str, str]) -> list[dict[str, Any]]:
    """The task's prediction with some controls' choices changed or added."""
    results = {result["from_name"]: result for result in _prediction(task)}
    for name, choice in changes.items():
        results[name] = {
            "from_name": name,
            "to_name": "photo",
            "type": "choices",
            "value": {"choices": [choice]},
        }
    return list(results.values())


def _download(client: httpx.Client, project_id: int, export_id: int) -> bytes:
    """The JSON of an export snapshot once Label Studio has written it."""
    deadline = time.monotonic() + 120
    while True:
        status = client.get(f"/api/projects/{project_id}/exports/{export_id}").json()["status"]
        if status == "completed":
            break
        assert status != "failed" and time.monotonic() < deadline, status
        time.sleep(0.5)
    download = client.get(
        f"/api/projects/{project_id}/exports/{export_id}/download", params={"exportType": "JSON"}
    )
    assert download.status_code == 200, download.text
    return download.content


def test_annotations_made_in_label_studio_become_verdicts_in_the_store(
    label_studio: LabelStudio, project: Project, scanhd: Scanhd, tmp_path: Path
) -> None:
    by_sample = {task["data"]["sample_id"]: task for task in project.tasks}
    accepted, revised, rejected = (by_sample[sample_id] for sample_id in scanhd.sample_ids)
    predicted_exposure = next(
        result["value"]["choices"][0]
        for result in _prediction(revised)
        if result["from_name"] == "exposure_time"
    )
    revised_exposure = next(level for level in ("60", "120", "240") if level != predicted_exposure)
    changes = {
        accepted["id"]: {},
        revised["id"]: {"exposure_time": revised_exposure},
        rejected["id"]: {"decision": "reject"},
    }
    with label_studio.client() as client:
        for task in (accepted, revised, rejected):
            posted = client.post(
                f"/api/tasks/{task['id']}/annotations",
                json={"result": _changed(task, changes[task["id"]])},
            )
            assert posted.status_code == 201, posted.text
        # An export snapshot with the annotators expanded carries their emails (the quick
        # export names them by id only).
        snapshot = client.post(
            f"/api/projects/{project.id}/exports/",
            json={"serialization_options": {"annotations__completed_by": {"only_id": False}}},
        )
        assert snapshot.status_code == 201, snapshot.text
        exported = _download(client, project.id, snapshot.json()["id"])
    export_file = tmp_path / "label-studio-export.json"
    export_file.write_bytes(exported)

    with pytest.MonkeyPatch.context() as env:
        env.setenv("SCANHD_DATABASE_URL", scanhd.database_url)
        env.setenv("SCANHD_DATA_DIR", str(scanhd.data_dir))
        assert main(["labelstudio", "import", str(export_file)]) == 0
        assert main(["labelstudio", "import", str(export_file)]) == 1  # the same file again

    engine = make_engine(scanhd.database_url)
    try:
        with session_factory(engine)() as session:
            verdicts = {
                verdict.sample_id: verdict
                for verdict in session.scalars(
                    select(Verdict).where(Verdict.sample_id.in_(scanhd.sample_ids))
                )
            }
            statuses = {
                sample_id: status
                for sample_id, status in session.execute(
                    select(Sample.id, Sample.status).where(Sample.id.in_(scanhd.sample_ids))
                )
            }
    finally:
        engine.dispose()
    decisions = {sample_id: verdict.decision for sample_id, verdict in verdicts.items()}
    assert decisions == {
        accepted["data"]["sample_id"]: "accept",
        revised["data"]["sample_id"]: "revise",
        rejected["data"]["sample_id"]: "reject",
    }
    revision = verdicts[revised["data"]["sample_id"]]
    assert revision.parameters is not None
    assert str(revision.parameters["exposure_time"]) == revised_exposure
    assert statuses[rejected["data"]["sample_id"]] == "rejected"
    assert {verdict.reviewer for verdict in verdicts.values()} == {
        f"labelstudio:{label_studio.email}"
    }
