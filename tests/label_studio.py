"""A real Label Studio server for the interop tests: the pinned release from its own venv
(``make label-studio``), on a free loopback port with its own data directory, telemetry and the
version check off, and a legacy API token for its REST API."""

from __future__ import annotations

import os
import secrets
import socket
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.processes import stop

ROOT = Path(__file__).resolve().parent.parent
VENV_ENV = "SCANHD_LABEL_STUDIO_VENV"
REQUIRE_ENV = "SCANHD_REQUIRE_LABEL_STUDIO"
DEFAULT_VENV = ROOT / ".venv-labelstudio"
START_TIMEOUT_S = 240
"""Label Studio migrates its own SQLite database on a first start: about a minute here, several
on a loaded machine."""
EMAIL = "reviewer@plant.example"


@dataclass(frozen=True)
class LabelStudio:
    url: str
    token: str
    email: str
    password: str

    def client(self) -> httpx.Client:
        return httpx.Client(
            base_url=self.url, headers={"Authorization": f"Token {self.token}"}, timeout=60
        )


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def label_studio_program() -> Path:
    """The ``label-studio`` program of the pinned venv; skips (or fails, when required) if the
    venv has not been made."""
    program = Path(os.environ.get(VENV_ENV, DEFAULT_VENV)) / "bin" / "label-studio"
    if not program.exists():
        hint = f"Label Studio is not installed at {program} (make label-studio)"
        if os.environ.get(REQUIRE_ENV) == "1":
            pytest.fail(f"{hint}, and {REQUIRE_ENV}=1 requires it")
        pytest.skip(hint)
    return program


@contextmanager
def running_label_studio(data_dir: Path) -> Iterator[LabelStudio]:
    """Label Studio on 127.0.0.1 until the block ends, its log in ``data_dir/server.log``."""
    program = label_studio_program()
    port = _free_port()
    server = LabelStudio(f"http://127.0.0.1:{port}", secrets.token_hex(20), EMAIL, "s3cret-pass")
    environment: dict[str, Any] = {
        **os.environ,
        "LABEL_STUDIO_BASE_DATA_DIR": str(data_dir),
        "LABEL_STUDIO_ENABLE_LEGACY_API_TOKEN": "true",
        "LATEST_VERSION_CHECK": "false",
        "COLLECT_ANALYTICS": "false",
        "SENTRY_DSN": "",
        "FRONTEND_SENTRY_DSN": "",
    }
    log = (data_dir / "server.log").open("wb")
    process = subprocess.Popen(
        [
            str(program),
            "start",
            "--no-browser",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--data-dir",
            str(data_dir),
            "--username",
            server.email,
            "--password",
            server.password,
            "--user-token",
            server.token,
        ],
        env=environment,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        _wait_until_ready(server, process, data_dir)
        yield server
    finally:
        stop(process)
        log.close()


def _wait_until_ready(
    server: LabelStudio, process: subprocess.Popen[bytes], data_dir: Path
) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    with server.client() as client:
        while time.monotonic() < deadline:
            if process.poll() is not None:
                log = (data_dir / "server.log").read_text(errors="replace")[-3000:]
                raise AssertionError(f"Label Studio exited with {process.returncode}:\n{log}")
            try:
                if client.get("/api/current-user/whoami").status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(1)
    raise AssertionError(f"Label Studio did not answer within {START_TIMEOUT_S} s")
