"""A real ``scanhd serve --workers 2`` for the benchmarks: started, restarted and stopped.

The service runs as a subprocess in a session of its own on a loopback port, with the data dir
and ``SCANHD_*`` settings the benchmark gives it (by default the SQLite file in the data dir).
The default world and the embedding cache can be linked in from another data dir, so nothing is
generated twice. Every process group a launch started is killed on the way out, including
workers a killed supervisor left behind.
"""

from __future__ import annotations

import argparse
import contextlib
import http.client
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from flywheel.synth.world import default_world

HOST = "127.0.0.1"
WORKERS = 2
START_TIMEOUT_S = 600.0
"""First start on a fresh machine generates and embeds the world before training."""
STOP_TIMEOUT_S = 30.0
REQUEST_TIMEOUT_S = 30.0
ADMIN_KEY = re.compile(r"admin API key[^:]*: (\S+)")
WORKER_STARTED = "Application startup complete"
GIB = 1024**3


@dataclass
class Server:
    """A running ``scanhd serve`` subprocess and what the bench needs to talk to it."""

    process: subprocess.Popen[str]
    data_dir: Path
    port: int
    log: IO[str]
    settings: dict[str, str] = field(default_factory=dict)
    """``SCANHD_*`` variables beside the data dir (e.g. ``SCANHD_DATABASE_URL``)."""
    groups: list[int] = field(default_factory=list)
    """Process groups of every launch, killed when the server is stopped."""
    admin_key: str = ""
    cell_key: str = ""
    prepared_s: float = 0.0
    """From launch to the admin key on stdout: migrate, train and register the default model."""
    ready_s: float = 0.0
    """From launch until every worker has finished its startup and ``/readyz`` answers."""

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.port}"

    @property
    def log_path(self) -> Path:
        return Path(self.log.name)

    def env(self) -> dict[str, str]:
        return service_env(self.data_dir, self.settings)

    def worker_pids(self) -> list[int]:
        """The uvicorn workers: the processes beside the supervisor holding its socket."""
        return [pid for pid in listening_pids(self.port) if pid != self.process.pid]

    def workers_started(self) -> int:
        """Workers that finished their startup since this launch (replacements included)."""
        return self.log_path.read_text(errors="replace").count(WORKER_STARTED)

    def connection(self) -> http.client.HTTPConnection:
        return http.client.HTTPConnection(HOST, self.port, timeout=REQUEST_TIMEOUT_S)


def service_env(data_dir: Path, settings: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment of the service and its commands: this data dir and these settings
    (the SQLite file in the data dir unless they name a database)."""
    env = {
        name: value
        for name, value in os.environ.items()
        if not name.startswith("SCANHD_") and name != "PROMETHEUS_MULTIPROC_DIR"
    }
    env.update(SCANHD_DATA_DIR=str(data_dir), HF_HUB_OFFLINE="1", TRANSFORMERS_OFFLINE="1")
    env.update(settings or {})
    return env


def listening_pids(port: int) -> list[int]:
    """The processes holding the listening socket on ``port``: the workers and their parent."""
    inodes = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with contextlib.suppress(OSError):
            for line in Path(table).read_text().splitlines()[1:]:
                fields = line.split()
                if int(fields[1].rsplit(":", 1)[1], 16) == port and fields[3] == "0A":
                    inodes.add(f"socket:[{fields[9]}]")
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        with contextlib.suppress(OSError):
            if any(os.readlink(fd) in inodes for fd in (entry / "fd").iterdir()):
                pids.append(int(entry.name))
    return sorted(pids)


def worker_processes(server: Server) -> list[int]:
    """The ``scanhd worker`` processes that ``scanhd serve`` started (its single-machine mode)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError):
            parent = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            command = (stat.parent / "cmdline").read_bytes().split(b"\0")
            if parent == server.process.pid and b"app.worker.loop" in command:
                found.append(int(stat.parent.name))
    return found


def rss_bytes(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError(f"no VmRSS for process {pid}")


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind((HOST, 0))
        port: int = probe.getsockname()[1]
        return port


def scanhd_command() -> str:
    beside = Path(sys.executable).parent / "scanhd"
    found = str(beside) if beside.exists() else shutil.which("scanhd")
    if found is None:
        raise RuntimeError("the scanhd command is not installed (run make install)")
    return found


def link_shared_data(source: Path, service_dir: Path) -> None:
    """Let the service's data dir reuse the world and embedding cache under ``source``."""
    default_world(source)  # generated here on a fresh machine, once
    (source / "embeddings").mkdir(parents=True, exist_ok=True)
    for name in ("world", "embeddings"):
        (service_dir / name).symlink_to((source / name).resolve(), target_is_directory=True)


def speed_arguments(description: str | None) -> argparse.Namespace:
    """The options the speed benchmarks share: the data to reuse and each phase's length."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument(
        "--data-dir", type=Path, default=Path("var"), help="the world and embeddings to reuse"
    )
    parser.add_argument(
        "--phase-seconds", type=float, default=20.0, help="length of each speed phase"
    )
    return parser.parse_args()


@contextlib.contextmanager
def fresh_service_dir(source: Path) -> Iterator[Path]:
    """A temporary data dir for a service that reuses the world and embeddings under ``source``."""
    with tempfile.TemporaryDirectory(prefix="scanhd-bench-") as temporary:
        service_dir = Path(temporary)
        link_shared_data(source, service_dir)
        yield service_dir


@contextlib.contextmanager
def running_server(data_dir: Path, settings: Mapping[str, str] | None = None) -> Iterator[Server]:
    """Start ``scanhd serve`` on a free port and stop it on the way out, whatever happened."""
    port = free_port()
    launched = time.perf_counter()
    log = (data_dir / "service.log").open("w")
    server = Server(
        _launch(data_dir, port, settings, log), data_dir, port, log, dict(settings or {})
    )
    server.groups.append(server.process.pid)
    try:
        server.admin_key = _read_admin_key(server.process)
        server.prepared_s = time.perf_counter() - launched
        _wait_until_ready(server, launched + START_TIMEOUT_S)
        server.ready_s = time.perf_counter() - launched
        server.cell_key = create_key(server, "cell")
        yield server
    finally:
        _stop(server)


def restart(server: Server) -> None:
    """Launch ``scanhd serve`` again on the server's port, data dir and settings, as a process
    supervisor does after the old one died; returns at once (the store is prepared already,
    so no admin key is printed). Each launch logs to a file of its own."""
    server.log.close()
    log_path = server.data_dir / f"service.{len(server.groups)}.log"
    server.log = log_path.open("w")
    server.process = _launch(
        server.data_dir, server.port, server.settings, server.log, stdout=server.log
    )
    server.groups.append(server.process.pid)


def wait_until_ready(server: Server, timeout_s: float = START_TIMEOUT_S) -> None:
    _wait_until_ready(server, time.perf_counter() + timeout_s)


def _launch(
    data_dir: Path,
    port: int,
    settings: Mapping[str, str] | None,
    log: IO[str],
    stdout: IO[str] | int = subprocess.PIPE,
) -> subprocess.Popen[str]:
    """``scanhd serve`` in a session of its own: stderr to ``log``, stdout piped to read the
    admin key of a first start."""
    return subprocess.Popen(
        [scanhd_command(), "serve", "--workers", str(WORKERS), "--port", str(port), "--quiet"],
        env=service_env(data_dir, settings),
        stdout=stdout,
        stderr=log,
        text=True,
        start_new_session=True,
    )


def _read_admin_key(process: subprocess.Popen[str]) -> str:
    assert process.stdout is not None
    found: list[str] = []

    def read() -> None:
        assert process.stdout is not None
        for line in process.stdout:  # drained to the end so the pipe never fills
            match = ADMIN_KEY.search(line)
            if match and not found:
                found.append(match.group(1))

    reader = threading.Thread(target=read, name="server-stdout", daemon=True)
    reader.start()
    deadline = time.monotonic() + START_TIMEOUT_S
    while not found:
        if process.poll() is not None:
            raise RuntimeError(f"scanhd serve exited with status {process.returncode}")
        if time.monotonic() > deadline:
            raise RuntimeError("scanhd serve printed no admin key")
        time.sleep(0.05)
    return found[0]


def _wait_until_ready(server: Server, deadline: float) -> None:
    """Every worker of this launch logged its startup and ``/readyz`` says ready."""
    while time.perf_counter() < deadline:
        if server.process.poll() is not None:
            raise RuntimeError(f"scanhd serve exited, see {server.log_path}")
        if server.workers_started() >= WORKERS and get(server, "/readyz")[0] == 200:
            return
        time.sleep(0.1)
    raise RuntimeError(f"the service was not ready in time, see {server.log_path}")


def create_key(server: Server, role: str) -> str:
    """A new key of ``role``, made with ``scanhd keys create`` on the server's database."""
    done = subprocess.run(
        [scanhd_command(), "keys", "create", "--role", role, "--name", f"bench-{role}"],
        env=server.env(),
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    if done.returncode != 0:
        raise RuntimeError(f"scanhd keys create failed ({done.returncode}): {done.stderr}")
    return done.stdout.split()[0]


def _stop(server: Server) -> None:
    process = server.process
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)  # the supervisor stops its workers
        try:
            process.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=STOP_TIMEOUT_S)
    for group in server.groups:  # workers left behind by a crashed or killed supervisor
        with contextlib.suppress(ProcessLookupError):
            os.killpg(group, signal.SIGKILL)
    server.log.close()


def get(server: Server, path: str) -> tuple[int, bytes]:
    """``GET path``; status 0 when the service did not answer."""
    connection = server.connection()
    try:
        connection.request("GET", path)
        response = connection.getresponse()
        return response.status, response.read()
    except (OSError, http.client.HTTPException):
        return 0, b""
    finally:
        connection.close()


def post_json(
    server: Server, path: str, key: str, body: dict[str, Any] | None = None
) -> tuple[int, dict[str, Any]]:
    """``POST path`` with a JSON body as ``key``; status 0 when the service did not answer."""
    connection = server.connection()
    try:
        headers = {"X-API-Key": key, "Content-Type": "application/json"}
        connection.request("POST", path, body=json.dumps(body or {}), headers=headers)
        response = connection.getresponse()
        return response.status, json.loads(response.read() or b"{}")
    except (OSError, http.client.HTTPException, json.JSONDecodeError):
        return 0, {}
    finally:
        connection.close()
