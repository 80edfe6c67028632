"""Clients that stop sending their body, or go away in the middle of it, against a real server
process over raw sockets (the in-process test client can do neither)."""

from __future__ import annotations

import json
import socket
import time
import uuid
from collections.abc import Iterator

import pytest

from flywheel.store.database import sqlite_url, upgrade
from tests.app.service.conftest import Artifact, register, role_keys
from tests.app.service.server_process import ServerProcess, multipart, request, serving

BODY_TIMEOUT_S = 1.0
ANSWER_WAIT_S = 30.0
"""How long the client waits for an answer (the old behaviour was to never answer)."""


@pytest.fixture(scope="module")
def server(
    tmp_path_factory: pytest.TempPathFactory, model: Artifact
) -> Iterator[tuple[ServerProcess, str]]:
    """A served SQLite database with the small model; yields the server and a cell key."""
    root = tmp_path_factory.mktemp("stalled")
    url = sqlite_url(root / "scanhd.db")
    upgrade(url)
    register(url, model, active=model.version)
    cell_key = role_keys(url)["cell"]
    with serving(url, root / "data", root / "server.log", body_timeout_s=BODY_TIMEOUT_S) as served:
        yield served, cell_key


def partial_request(route: str, cell_key: str, photo: bytes, request_id: str) -> bytes:
    """A request head announcing a body 1,000 bytes longer than the half of it that follows."""
    if route == "/v1/recommend":
        body, content_type = multipart({"instruction": "check the solder joints"}, photo)
    else:
        body = json.dumps({"recommendation_id": "0" * 32, "outcome": "ok", "note": "x" * 4000})
        body, content_type = body.encode(), "application/json"
    head = (
        f"POST {route} HTTP/1.1\r\nHost: 127.0.0.1\r\nX-API-Key: {cell_key}\r\n"
        f"X-Request-ID: {request_id}\r\nContent-Type: {content_type}\r\n"
        f"Content-Length: {len(body) + 1000}\r\n\r\n"
    )
    return head.encode() + body[: len(body) // 2]


def read_answer(sock: socket.socket) -> bytes:
    """Everything the server sends until it closes the connection."""
    sock.settimeout(ANSWER_WAIT_S)
    received = b""
    while chunk := sock.recv(65536):
        received += chunk
    return received


ROUTES = ("/v1/recommend", "/v1/feedback")


@pytest.mark.parametrize("route", ROUTES)
def test_a_stalled_body_is_408_and_the_connection_closed(
    server: tuple[ServerProcess, str], photo: bytes, route: str
) -> None:
    served, cell_key = server
    with served.socket() as sock:
        sock.sendall(partial_request(route, cell_key, photo, uuid.uuid4().hex))
        answer = read_answer(sock)
    head, _, body = answer.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 408 "), answer
    error = json.loads(body)["error"]
    assert error["code"] == "request_timeout"
    assert f"{BODY_TIMEOUT_S:g} s" in error["message"]


def request_lines(served: ServerProcess, request_id: str) -> list[dict[str, object]]:
    deadline = time.monotonic() + ANSWER_WAIT_S
    while time.monotonic() < deadline:
        lines = [line for line in served.log_lines() if line.get("request_id") == request_id]
        if lines:
            return lines
        time.sleep(0.1)
    raise AssertionError(f"no log line of request {request_id}")


def requests_counted(served: ServerProcess, route: str, status: int) -> float:
    status_code, text, _ = request(served.connection(), "GET", "/metrics")
    assert status_code == 200 and isinstance(text, str)
    labels = f'method="POST",route="{route}",status="{status}"'
    for line in text.splitlines():
        if line.startswith(f"scanhd_http_requests_total{{{labels}}}"):
            return float(line.split()[-1])
    return 0.0


@pytest.mark.parametrize("route", ROUTES)
def test_a_client_gone_mid_body_is_one_info_line_and_no_500(
    server: tuple[ServerProcess, str], photo: bytes, route: str
) -> None:
    served, cell_key = server
    gone_before = requests_counted(served, route, 499)
    request_id = uuid.uuid4().hex
    with served.socket() as sock:
        sock.sendall(partial_request(route, cell_key, photo, request_id))
    lines = request_lines(served, request_id)
    time.sleep(0.5)  # room for a traceback line, had there been one
    assert [(line["level"], line["status"]) for line in lines] == [("info", 499)]
    assert [line for line in served.log_lines() if line.get("level") not in ("info", None)] == []
    assert not any("Traceback" in str(line) for line in served.log_lines())
    assert requests_counted(served, route, 500) == 0
    assert requests_counted(served, route, 499) == gone_before + 1
