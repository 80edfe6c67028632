"""A worker of ``scanhd serve --workers 2`` killed with SIGKILL is replaced by a new process that
loads the model and answers, against a real server process.

Which process answered a request is read from ``/proc``: the one holding the server side of the
request's TCP connection.
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from flywheel.store.database import sqlite_url, upgrade
from tests.app.service.conftest import Artifact, register, role_keys
from tests.app.service.server_process import ServerProcess, multipart, request, serving

REPLACED_WITHIN_S = 60.0
"""Give up on a replacement after this long: a cell that ran a minute at half capacity after one
worker died is the failure this test is about (it was 90 s). A replacement takes a few seconds."""

ACCEPTED_WITHIN_S = 10.0
"""Give up on idle workers accepting new connections after this long."""


@pytest.fixture(scope="module")
def server(
    tmp_path_factory: pytest.TempPathFactory, model: Artifact
) -> Iterator[tuple[ServerProcess, str]]:
    """Two workers on a SQLite database with the small model; yields the server and a cell key."""
    root = tmp_path_factory.mktemp("workers")
    url = sqlite_url(root / "scanhd.db")
    upgrade(url)
    register(url, model, active=model.version)
    cell_key = role_keys(url)["cell"]
    with serving(url, root / "data", root / "server.log", workers=2) as served:
        yield served, cell_key


def _socket_inode(local_port: int, remote_port: int) -> str:
    """The inode of the TCP socket bound to ``local_port`` and connected to ``remote_port``."""
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            local, remote, inode = fields[1], fields[2], fields[9]
            if int(local.rsplit(":", 1)[1], 16) == local_port and (
                int(remote.rsplit(":", 1)[1], 16) == remote_port
            ):
                return inode
    raise AssertionError(f"no socket from port {local_port} to port {remote_port}")


def _listening_inodes(port: int) -> set[str]:
    """The inodes of the TCP sockets listening on ``port``."""
    inodes = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            listening = fields[3] == "0A"
            if listening and int(fields[1].rsplit(":", 1)[1], 16) == port:
                inodes.add(fields[9])
    return inodes


def _pids() -> list[int]:
    return [int(name) for name in os.listdir("/proc") if name.isdigit()]


def _holders(inode: str) -> set[int]:
    """The processes other than this one with the socket ``inode`` open."""
    target = f"socket:[{inode}]"
    holders = set()
    for pid in _pids():
        if pid == os.getpid():
            continue
        try:
            descriptors = os.listdir(f"/proc/{pid}/fd")
            if any(os.readlink(f"/proc/{pid}/fd/{fd}") == target for fd in descriptors):
                holders.add(pid)
        except OSError:  # the process ended, or is not ours to read
            continue
    return holders


def _holder(inode: str) -> int:
    """The process other than this one with the socket ``inode`` open."""
    holders = _holders(inode)
    assert holders, f"no process holds socket {inode}"
    return min(holders)


def answering_worker(served: ServerProcess, cell_key: str, photo: bytes) -> int | None:
    """The pid of the worker that answers a recommendation on a new connection, or None when
    the server does not answer it with 200."""
    connection = served.connection()
    try:
        connection.connect()
        assert connection.sock is not None
        client_port = connection.sock.getsockname()[1]
        body, content_type = multipart({"instruction": "check the solder joints"}, photo)
        headers = {"X-API-Key": cell_key, "Content-Type": content_type}
        status, _, _ = request(connection, "POST", "/v1/recommend", body, headers)
        if status != 200:
            return None
        return _holder(_socket_inode(served.port, client_port))
    except OSError:
        return None
    finally:
        connection.close()


def workers_before(served: ServerProcess, cell_key: str, photo: bytes) -> set[int]:
    """The pids of both serving workers, from answers on new connections."""
    seen: set[int] = set()
    deadline = time.monotonic() + REPLACED_WITHIN_S
    while len(seen) < 2 and time.monotonic() < deadline:
        pid = answering_worker(served, cell_key, photo)
        if pid is not None:
            seen.add(pid)
    assert len(seen) == 2, f"answers came from {seen} only"
    return seen


def replacement_after_kill(
    served: ServerProcess, cell_key: str, photo: bytes, *, stop_first: bool
) -> tuple[int, int, float]:
    """Kill one worker (stopped first, so that the supervisor is waiting on its health check
    when it dies, when ``stop_first``); the killed pid, the new worker's pid and the seconds
    from the kill to the new worker's first answer."""
    before = workers_before(served, cell_key, photo)
    victim = min(before)
    if stop_first:
        os.kill(victim, signal.SIGSTOP)
        time.sleep(1.0)  # the supervisor pings every 0.5 s: it now waits on the stopped worker
    killed = time.monotonic()
    os.kill(victim, signal.SIGKILL)
    deadline = killed + REPLACED_WITHIN_S
    while time.monotonic() < deadline:
        pid = answering_worker(served, cell_key, photo)
        if pid is not None and pid not in before:
            return victim, pid, time.monotonic() - killed
    raise AssertionError(f"worker {victim} was not replaced within {REPLACED_WITHIN_S:g} s")


def accepting_workers(served: ServerProcess, local_ports: list[int]) -> set[int]:
    """The workers holding the server side of the connections from ``local_ports``, once every
    one of them has been accepted (an unaccepted connection is held by no process)."""
    deadline = time.monotonic() + ACCEPTED_WITHIN_S
    while True:
        holders = [_holders(_socket_inode(served.port, port)) for port in local_ports]
        if all(holders):
            return {min(pids) for pids in holders}
        assert time.monotonic() < deadline, f"{holders.count(set())} connections not accepted"
        time.sleep(0.05)


def listening_sockets_by_worker(served: ServerProcess, workers: set[int]) -> dict[int, set[str]]:
    """For each worker pid, the inodes of the sockets listening on the server's port it holds."""
    held: dict[int, set[str]] = {pid: set() for pid in workers}
    for inode in _listening_inodes(served.port):
        for pid in _holders(inode) & workers:
            held[pid].add(inode)
    return held


@pytest.mark.slow
def test_each_worker_listens_on_a_socket_of_its_own(
    server: tuple[ServerProcess, str], photo: bytes
) -> None:
    """With one socket shared by both workers, the worker whose event loop was least busy took
    most new connections (7 of 8); with a socket each the kernel spreads them."""
    served, cell_key = server
    workers = workers_before(served, cell_key, photo)
    held = listening_sockets_by_worker(served, workers)
    assert all(len(inodes) == 1 for inodes in held.values()), held
    first, second = held.values()
    assert first != second, f"both workers listen on socket {first}"
    connections = [served.socket() for _ in range(16)]
    try:
        local_ports = [connection.getsockname()[1] for connection in connections]
        accepted_by = accepting_workers(served, local_ports)
    finally:
        for connection in connections:
            connection.close()
    assert accepted_by == workers


@pytest.mark.slow
@pytest.mark.parametrize("stop_first", [False, True], ids=["killed", "killed_during_ping"])
def test_a_killed_worker_is_replaced_by_one_that_serves(
    server: tuple[ServerProcess, str], photo: bytes, stop_first: bool
) -> None:
    served, cell_key = server
    victim, pid, seconds = replacement_after_kill(served, cell_key, photo, stop_first=stop_first)
    print(f"worker {victim} replaced by {pid}: answering {seconds:.1f} s after the kill")
    messages = [str(line.get("message")) for line in served.log_lines()]
    assert f"Child process [{victim}] died" in messages
    # The dead worker's socket is closed, and the replacement listens on one of its own.
    assert len(_listening_inodes(served.port)) == 2
    assert all(listening_sockets_by_worker(served, {pid}).values())
