"""The review page's fixtures: review items made through the real API, a real uvicorn server on a
loopback port over SQLite for the browser, and headless Chromium driven by selenium."""

from __future__ import annotations

import os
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
from fastapi.testclient import TestClient
from selenium import webdriver
from selenium.webdriver.chrome.options import Options
from selenium.webdriver.chrome.service import Service as ChromeService
from selenium.webdriver.remote.webdriver import WebDriver

from app.main import create_app
from app.settings import Settings
from flywheel.store.database import sqlite_url, upgrade
from tests.app.service import conftest as service_fixtures
from tests.app.service.conftest import Artifact, register, role_keys

# The service tests' fixtures, for the page tests over the TestClient and for the live server.
model = service_fixtures.model
world_photos = service_fixtures.world_photos
service = service_fixtures.service
photo = service_fixtures.photo

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
REQUIRE_BROWSER_ENV = "SCANHD_REQUIRE_BROWSER"
BROWSER_HINT = "headless Chromium is not installed (apt-get install chromium chromium-driver)"

Client = httpx.Client | TestClient
"""The live server's HTTP client or the in-process one: both speak to the real app."""


def queue_saturated_scan(client: Client, cell_key: str, photo: bytes) -> str:
    """Recommend for a photo and report the scan as saturated, which queues it for review.

    Returns the feedback's sample id.
    """
    headers = {"X-API-Key": cell_key}
    answer = client.post(
        "/v1/recommend",
        files={"image": ("photo.jpg", photo, "image/jpeg")},
        data={"instruction": "check the solder joints up close"},
        headers=headers,
    )
    assert answer.status_code == 200, answer.text
    advice = {name: choice["value"] for name, choice in answer.json()["parameters"].items()}
    feedback = client.post(
        "/v1/feedback",
        json={
            "recommendation_id": answer.json()["recommendation_id"],
            "parameters_used": advice,
            "outcome": "saturated",
        },
        headers=headers,
    )
    assert feedback.status_code == 201, feedback.text
    sample_id: str = feedback.json()["sample_id"]
    return sample_id


def review_item_of(client: Client, reviewer_key: str, sample_id: str) -> dict[str, Any]:
    """The open queue item about ``sample_id``, from the JSON review API."""
    listing = client.get("/v1/review/queue", headers={"X-API-Key": reviewer_key})
    assert listing.status_code == 200, listing.text
    items = [
        item for item in listing.json()["data"] if (item["sample"] or {}).get("id") == sample_id
    ]
    assert len(items) == 1, listing.json()
    item: dict[str, Any] = items[0]
    return item


@dataclass(frozen=True)
class LiveServer:
    url: str
    keys: dict[str, str]
    sample_ids: list[str]
    """The samples whose saturated scans were queued, in the order they were sent."""

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=60)


def _free_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    return sock


@pytest.fixture(scope="module")
def live_server(
    tmp_path_factory: pytest.TempPathFactory, model: Artifact, world_photos: list[Path]
) -> Iterator[LiveServer]:
    """The app under uvicorn on 127.0.0.1 and a free port, with three feedback items queued."""
    root = tmp_path_factory.mktemp("review-page")
    url = sqlite_url(root / "scanhd.db")
    upgrade(url)
    register(url, model, active=model.version)
    keys = role_keys(url)
    app = create_app(Settings(data_dir=root / "data", database_url=url, retrain_after_samples=0))
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning"))
    sock = _free_socket()
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 120
        while not server.started:
            assert thread.is_alive() and time.monotonic() < deadline, "the server did not start"
            time.sleep(0.1)
        host, port = sock.getsockname()
        live = LiveServer(f"http://{host}:{port}", keys, [])
        with live.client() as client:
            for photo in world_photos[:3]:
                live.sample_ids.append(
                    queue_saturated_scan(client, keys["cell"], photo.read_bytes())
                )
        yield live
    finally:
        server.should_exit = True
        thread.join(timeout=60)
        sock.close()


@pytest.fixture(scope="module")
def browser() -> Iterator[WebDriver]:
    if not (CHROMIUM.exists() and CHROMEDRIVER.exists()):
        if os.environ.get(REQUIRE_BROWSER_ENV) == "1":
            pytest.fail(f"{BROWSER_HINT}, and {REQUIRE_BROWSER_ENV}=1 requires it")
        pytest.skip(BROWSER_HINT)
    options = Options()
    options.binary_location = str(CHROMIUM)
    for argument in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage"):
        options.add_argument(argument)
    options.add_argument("--window-size=1280,1600")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})  # CSP violations among them
    driver = webdriver.Chrome(options=options, service=ChromeService(str(CHROMEDRIVER)))
    driver.implicitly_wait(5)
    try:
        yield driver
    finally:
        driver.quit()
