"""``scanhd serve`` in its own process on a free loopback port, for what only a real server
shows: connections kept alive across answers, clients that stall or vanish mid-body, and the
log lines and metrics those leave behind."""

from __future__ import annotations

import http.client
import json
import os
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tests.postgres import free_port
from tests.processes import stop

START_TIMEOUT_S = 180
"""A worker loads the encoder and the model before it is ready; a busy 2-core machine is slow."""


@dataclass(frozen=True)
class ServerProcess:
    port: int
    log_path: Path

    def connection(self) -> http.client.HTTPConnection:
        return http.client.HTTPConnection("127.0.0.1", self.port, timeout=60)

    def socket(self) -> socket.socket:
        return socket.create_connection(("127.0.0.1", self.port), timeout=60)

    def log_lines(self) -> list[dict[str, Any]]:
        """The JSON log lines written so far; anything else on stderr as ``{"raw": line}``."""
        lines = []
        for line in self.log_path.read_text(encoding="utf-8").splitlines():
            try:
                lines.append(json.loads(line))
            except json.JSONDecodeError:
                lines.append({"raw": line})
        return lines


@contextmanager
def serving(
    url: str, data_dir: Path, log_path: Path, **settings: object
) -> Iterator[ServerProcess]:
    """One worker of ``scanhd serve`` on ``url`` and ``data_dir``, with ``SCANHD_<NAME>``
    settings; ready (model loaded) when this yields."""
    port = free_port()
    environment = {
        **os.environ,
        "SCANHD_DATABASE_URL": url,
        "SCANHD_DATA_DIR": str(data_dir),
        "SCANHD_PORT": str(port),
        "SCANHD_WORKERS": "1",
        "SCANHD_RETRAIN_AFTER_SAMPLES": "0",
        "SCANHD_RUN_WORKER": "false",  # a test that needs the worker asks for it
        **{f"SCANHD_{name.upper()}": str(value) for name, value in settings.items()},
    }
    environment.pop("PROMETHEUS_MULTIPROC_DIR", None)
    with log_path.open("wb") as log:
        process = subprocess.Popen(
            [sys.executable, "-m", "app.cli.main", "serve", "--quiet"],
            env=environment,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    server = ServerProcess(port, log_path)
    try:
        _wait_until_ready(server, process)
        yield server
    finally:
        stop(process)


def _wait_until_ready(server: ServerProcess, process: subprocess.Popen[bytes]) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        assert process.poll() is None, server.log_path.read_text(encoding="utf-8")
        try:
            connection = server.connection()
            connection.request("GET", "/readyz")
            if connection.getresponse().status == 200:
                connection.close()
                return
            connection.close()
        except OSError:
            pass
        time.sleep(0.2)
    raise AssertionError(f"the server was not ready in {START_TIMEOUT_S} s")


def multipart(fields: dict[str, str], image: bytes) -> tuple[bytes, str]:
    """A ``multipart/form-data`` body with ``fields`` and ``image`` as a JPEG file; returns
    the body and its content type."""
    boundary = uuid.uuid4().hex
    parts = [
        f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"\r\n\r\n{value}\r\n'.encode()
        for name, value in fields.items()
    ]
    parts.append(
        f'--{boundary}\r\nContent-Disposition: form-data; name="image"; '
        'filename="photo.jpg"\r\nContent-Type: image/jpeg\r\n\r\n'.encode()
        + image
        + b"\r\n"
    )
    parts.append(f"--{boundary}--\r\n".encode())
    return b"".join(parts), f"multipart/form-data; boundary={boundary}"


def request(
    connection: http.client.HTTPConnection,
    method: str,
    path: str,
    body: bytes | None = None,
    headers: dict[str, str] | None = None,
) -> tuple[int, dict[str, Any] | str, http.client.HTTPResponse]:
    """Send one request on ``connection``; the status, the JSON (or text) body, the response."""
    connection.request(method, path, body=body, headers=headers or {})
    response = connection.getresponse()
    raw = response.read().decode()
    is_json = response.getheader("content-type", "").startswith("application/json")
    return response.status, json.loads(raw) if is_json else raw, response
