"""Benchmark of the HTTP service: a real ``scanhd serve --workers 2`` under a real HTTP load.

Run with ``make bench`` (after the core benchmark). The service runs as a subprocess on a free
loopback port with its own temporary data directory and SQLite database; the default world
and the embedding cache are linked in from ``--data-dir`` (the core benchmark's, ``var``), so
nothing is generated twice. The load generator is a pool of threads, each with one keep-alive
``http.client`` connection, sending multipart ``POST /v1/recommend`` requests with real
640x480 JPEGs of the default world and a small set of instructions that repeat. Every load is
bounded in requests and in time. Printed beside their targets:

- first start (migrate, train the default model from cached embeddings, start the workers);
- latency at concurrency 1 (p50 target <= 25 ms), throughput at concurrency 8 (target >= 100
  requests/s), p99 at concurrency 32;
- the share of server time in decode, encode, inference and storage (``Server-Timing``);
- resident memory per worker (target <= 1.5 GB) before and after a 10,000-request soak (flat
  within 10%);
- activating a second model version while the load runs: no failed request, and every worker
  answers with the new version within 5 s.
"""

from __future__ import annotations

import argparse
import contextlib
import http.client
import itertools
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
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import httpx

from benchmarks.figures import at_least, at_most, percentiles_ms, row, section
from benchmarks.flywheel import bench_correction
from flywheel.models import train_model
from flywheel.store import versions
from flywheel.store.database import make_engine, session_factory, sqlite_url, transaction
from flywheel.synth.world import default_world
from scanhd.dataset import read_dataset
from scanhd.encoders.cache import EmbeddingCache
from scanhd.encoders.lite import LiteEncoder
from scanhd.profile import load_profile
from scanhd.training import TrainingConfig

HOST = "127.0.0.1"
WORKERS = 2
START_TIMEOUT_S = 600.0
"""First start on a fresh machine generates and embeds the world before training."""
STOP_TIMEOUT_S = 30.0
REQUEST_TIMEOUT_S = 30.0
STAGES = ("decode", "encode", "inference", "storage")
ADMIN_KEY = re.compile(r"admin API key[^:]*: (\S+)")
GIB = 1024**3
SOAK_LIMIT_S = 360.0
"""The soak stops here even if not all its requests were sent (a busy machine)."""


@dataclass(frozen=True)
class Body:
    """One ready-to-send multipart request body."""

    content: bytes
    content_type: str


@dataclass(frozen=True)
class Result:
    started: float
    """``time.perf_counter()`` when the request was sent."""
    seconds: float
    status: int
    """HTTP status, or 0 when the connection failed."""
    model_version: str | None
    timings: dict[str, float]


@dataclass
class Server:
    """A running ``scanhd serve`` subprocess and what the bench needs to talk to it."""

    process: subprocess.Popen[str]
    data_dir: Path
    port: int
    log: IO[str]
    admin_key: str = ""
    cell_key: str = ""
    prepared_s: float = 0.0
    """From launch to the admin key on stdout: migrate, train and register the default model."""
    ready_s: float = 0.0
    """From launch until every worker has finished its startup and ``/readyz`` answers."""

    def env(self) -> dict[str, str]:
        return service_env(self.data_dir)

    def worker_pids(self) -> list[int]:
        """The uvicorn worker processes (spawned children of the supervisor)."""
        pids = []
        for child in _children(self.process.pid):
            try:
                command = Path(f"/proc/{child}/cmdline").read_bytes()
            except OSError:
                continue
            if b"spawn_main" in command:
                pids.append(child)
        return sorted(pids)

    def connection(self) -> http.client.HTTPConnection:
        return http.client.HTTPConnection(HOST, self.port, timeout=REQUEST_TIMEOUT_S)


def service_env(data_dir: Path) -> dict[str, str]:
    """The environment of the service and its commands: this data dir, its SQLite file."""
    env = {
        name: value
        for name, value in os.environ.items()
        if not name.startswith("SCANHD_") and name != "PROMETHEUS_MULTIPROC_DIR"
    }
    env.update(SCANHD_DATA_DIR=str(data_dir), HF_HUB_OFFLINE="1", TRANSFORMERS_OFFLINE="1")
    return env


def _children(pid: int) -> list[int]:
    children = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        # pid (comm) state ppid ...; comm may hold spaces, so split after its closing paren
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            children.append(int(entry.name))
    return children


def cpu_seconds(pids: Sequence[int]) -> float:
    """User plus system CPU time the processes have used so far."""
    total = 0
    for pid in pids:
        with contextlib.suppress(OSError):
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])  # utime, stime (fields 14 and 15)
    return total / os.sysconf("SC_CLK_TCK")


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


@contextlib.contextmanager
def running_server(data_dir: Path) -> Iterator[Server]:
    """Start ``scanhd serve`` on a free port and stop it on the way out, whatever happened."""
    port = free_port()
    log = (data_dir / "service.log").open("w")
    launched = time.perf_counter()
    process = subprocess.Popen(
        [scanhd_command(), "serve", "--workers", str(WORKERS), "--port", str(port), "--quiet"],
        env=service_env(data_dir),
        stdout=subprocess.PIPE,
        stderr=log,
        text=True,
        start_new_session=True,
    )
    server = Server(process, data_dir, port, log)
    try:
        server.admin_key = _read_admin_key(process)
        server.prepared_s = time.perf_counter() - launched
        _wait_until_ready(server, launched + START_TIMEOUT_S)
        server.ready_s = time.perf_counter() - launched
        server.cell_key = create_key(server, "cell")
        yield server
    finally:
        _stop(process)
        log.close()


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
    """Every worker logged its startup and ``/readyz`` says ready."""
    log_path = server.data_dir / "service.log"
    while time.perf_counter() < deadline:
        if server.process.poll() is not None:
            raise RuntimeError(f"scanhd serve exited, see {log_path}")
        started = log_path.read_text().count("Application startup complete")
        if started >= WORKERS and _get(server, "/readyz")[0] == 200:
            return
        time.sleep(0.1)
    raise RuntimeError(f"the service was not ready in time, see {log_path}")


def create_key(server: Server, role: str) -> str:
    """A new key of ``role``, made with ``scanhd keys create`` on the server's database."""
    done = subprocess.run(
        [scanhd_command(), "keys", "create", "--role", role, "--name", f"bench-{role}"],
        env=server.env(),
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    return done.stdout.split()[0]


def _stop(process: subprocess.Popen[str]) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)  # the supervisor stops its workers
        try:
            process.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)  # the group started with this server
            process.wait(timeout=STOP_TIMEOUT_S)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)  # a worker left behind by a crashed supervisor


def _get(server: Server, path: str) -> tuple[int, bytes]:
    connection = server.connection()
    try:
        connection.request("GET", path)
        response = connection.getresponse()
        return response.status, response.read()
    except OSError:
        return 0, b""
    finally:
        connection.close()


def _post_json(server: Server, path: str, key: str) -> tuple[int, dict[str, Any]]:
    connection = server.connection()
    try:
        connection.request("POST", path, headers={"X-API-Key": key})
        response = connection.getresponse()
        return response.status, json.loads(response.read())
    finally:
        connection.close()


def request_bodies(world: Path, count: int) -> list[Body]:
    """Multipart bodies for ``count`` photos of distinct objects, each with its instruction."""
    bodies = []
    seen: set[str] = set()
    with (world / "manifest.jsonl").open() as manifest:
        for line in manifest:
            sample = json.loads(line)
            if sample["object"] in seen:
                continue
            seen.add(sample["object"])
            photo = (world / sample["image"]).read_bytes()
            request = httpx.Request(
                "POST",
                f"http://{HOST}/v1/recommend",
                data={"instruction": sample["instruction"]},
                files={"image": ("photo.jpg", photo, "image/jpeg")},
            )
            bodies.append(Body(request.read(), request.headers["content-type"]))
            if len(bodies) == count:
                break
    return bodies


def parse_server_timing(header: str | None) -> dict[str, float]:
    timings = {}
    for part in (header or "").split(","):
        name, _, duration = part.strip().partition(";dur=")
        if name and duration:
            timings[name] = float(duration)
    return timings


class Load:
    """``concurrency`` threads sending recommends until ``count`` are sent, time is up or
    :meth:`stop` is called; each thread keeps one connection open."""

    def __init__(
        self,
        server: Server,
        bodies: Sequence[Body],
        *,
        concurrency: int,
        count: int,
        time_limit_s: float,
    ) -> None:
        self.results: list[Result] = []
        self._server = server
        self._bodies = bodies
        self._count = count
        self._deadline = time.monotonic() + time_limit_s
        self._sent = itertools.count()
        self._stopped = threading.Event()
        self._threads = [
            threading.Thread(target=self._run, name=f"load-{i}", daemon=True)
            for i in range(concurrency)
        ]
        self.started = time.perf_counter()
        self.wall_s = 0.0
        for thread in self._threads:
            thread.start()

    def running(self) -> bool:
        return any(thread.is_alive() for thread in self._threads)

    def stop(self) -> None:
        self._stopped.set()

    def join(self) -> Load:
        for thread in self._threads:
            thread.join()
        self.wall_s = time.perf_counter() - self.started
        return self

    def wait(self, every_s: float = 0.5, tick: Callable[[], None] | None = None) -> Load:
        """Until the load ends by itself, calling ``tick`` every ``every_s`` seconds."""
        while self.running():
            time.sleep(every_s)
            if tick is not None:
                tick()
        return self.join()

    def _run(self) -> None:
        connection = self._server.connection()
        headers = {"X-API-Key": self._server.cell_key}
        try:
            while not self._stopped.is_set() and time.monotonic() < self._deadline:
                sent = next(self._sent)
                if sent >= self._count:
                    return
                body = self._bodies[sent % len(self._bodies)]
                result = self._send(connection, body, headers)
                if result.status == 0:
                    connection.close()
                    connection = self._server.connection()
                self.results.append(result)
        finally:
            connection.close()

    @staticmethod
    def _send(
        connection: http.client.HTTPConnection, body: Body, headers: dict[str, str]
    ) -> Result:
        started = time.perf_counter()
        try:
            connection.request(
                "POST",
                "/v1/recommend",
                body=body.content,
                headers={**headers, "Content-Type": body.content_type},
            )
            response = connection.getresponse()
            content = response.read()
        except (OSError, http.client.HTTPException):
            return Result(started, time.perf_counter() - started, 0, None, {})
        seconds = time.perf_counter() - started
        version = json.loads(content).get("model_version") if response.status == 200 else None
        timings = parse_server_timing(response.getheader("Server-Timing"))
        return Result(started, seconds, response.status, version, timings)


@dataclass
class Summary:
    """What one load phase measured."""

    results: list[Result]
    wall_s: float
    server_cpu_s: float
    """CPU time of the workers during the phase."""
    client_cpu_s: float
    """CPU time of this process (the load generator) during the phase."""
    failures: int = field(init=False)

    def __post_init__(self) -> None:
        self.failures = sum(result.status != 200 for result in self.results)

    @property
    def statuses(self) -> str:
        counts = Counter(result.status for result in self.results if result.status != 200)
        return ", ".join(f"{count} x {status or 'no answer'}" for status, count in counts.items())

    @property
    def throughput(self) -> float:
        return len(self.results) / self.wall_s

    def latency_ms(self, *quantiles: float) -> list[float]:
        return percentiles_ms([result.seconds for result in self.results], quantiles)


@contextlib.contextmanager
def measured(server: Server) -> Iterator[Callable[[Load], Summary]]:
    """Yields a function that summarises a load with the CPU used since entering."""
    workers = server.worker_pids()
    server_cpu, client_cpu = cpu_seconds(workers), time.process_time()

    def summarise(run: Load) -> Summary:
        return Summary(
            run.results,
            run.wall_s,
            cpu_seconds(workers) - server_cpu,
            time.process_time() - client_cpu,
        )

    yield summarise


def load(
    server: Server, bodies: Sequence[Body], concurrency: int, count: int, time_limit_s: float
) -> Summary:
    with measured(server) as summarise:
        run = Load(server, bodies, concurrency=concurrency, count=count, time_limit_s=time_limit_s)
        return summarise(run.wait())


def bench_first_start(server: Server) -> None:
    section(f"service: first start ({WORKERS} workers, lite encoder, cached world embeddings)")
    row("migrate, train and register the default model", server.prepared_s, "s")
    row("until every worker is ready", server.ready_s, "s")


def bench_latency(server: Server, bodies: Sequence[Body], scale: float) -> Summary:
    """Latency and throughput at concurrency 1, 8 and 32; returns the concurrency-1 phase."""
    load(server, bodies, concurrency=8, count=max(40, int(200 * scale)), time_limit_s=60)
    single = load(server, bodies, concurrency=1, count=max(30, int(400 * scale)), time_limit_s=60)
    eight = load(server, bodies, concurrency=8, count=max(80, int(1200 * scale)), time_limit_s=45)
    many = load(server, bodies, concurrency=32, count=max(160, int(1200 * scale)), time_limit_s=60)
    section("service: POST /v1/recommend, multipart 640x480 JPEG, repeating instructions")
    p50, p95, p99 = single.latency_ms(50, 95, 99)
    row("concurrency 1: p50 latency", p50, "ms", at_most(25))
    row("concurrency 1: p95 latency", p95, "ms")
    row("concurrency 1: p99 latency", p99, "ms")
    row("concurrency 8: throughput", eight.throughput, "req/s", at_least(100))
    p50, p99 = eight.latency_ms(50, 99)
    row("concurrency 8: p50 latency", p50, "ms")
    row("concurrency 8: p99 latency", p99, "ms")
    row("concurrency 32: p99 latency", many.latency_ms(99)[0], "ms")
    row("concurrency 32: throughput", many.throughput, "req/s")
    n8 = max(1, len(eight.results))
    row("server CPU per request (both workers, concurrency 8)", _cpu_ms(eight), "ms")
    row("load generator CPU per request (concurrency 8)", 1e3 * eight.client_cpu_s / n8, "ms")
    row("throughput the server CPU allows on 2 free cores", 2e3 / _cpu_ms(eight), "req/s")
    for name, phase in (("1", single), ("8", eight), ("32", many)):
        note = phase.statuses
        row(f"concurrency {name}: failed requests", phase.failures, "requests", at_most(0), note)
    return single


def _cpu_ms(summary: Summary) -> float:
    return 1e3 * summary.server_cpu_s / max(1, len(summary.results))


def bench_stages(single: Summary) -> None:
    """Where the server's time goes, from the ``Server-Timing`` header at concurrency 1."""
    answered = [result for result in single.results if result.status == 200]
    totals = {stage: sum(result.timings.get(stage, 0.0) for result in answered) for stage in STAGES}
    client_ms = 1e3 * sum(result.seconds for result in answered)
    staged_ms = sum(totals.values())
    section("service: share of the staged server time (Server-Timing, concurrency 1)")
    for stage in STAGES:
        share = 100 * totals[stage] / staged_ms if staged_ms else 0.0
        note = f"{totals[stage] / max(1, len(answered)):.2f} ms per request"
        row(f"{stage}", share, "%", note=note)
    outside = 100 * (client_ms - staged_ms) / client_ms if client_ms else 0.0
    row("client latency outside the stages (HTTP, form, key)", outside, "%")


def worker_rss(server: Server) -> dict[int, int]:
    return {pid: rss_bytes(pid) for pid in server.worker_pids()}


def bench_soak(server: Server, bodies: Sequence[Body], count: int, time_limit_s: float) -> None:
    before = worker_rss(server)
    peak = dict(before)

    def sample() -> None:
        for pid, rss in worker_rss(server).items():
            peak[pid] = max(peak.get(pid, 0), rss)

    with measured(server) as summarise:
        run = Load(server, bodies, concurrency=8, count=count, time_limit_s=time_limit_s)
        soak = summarise(run.wait(every_s=2.0, tick=sample))
    after = worker_rss(server)
    section(f"service: soak of {len(soak.results)} requests at concurrency 8")
    row("throughput over the soak", soak.throughput, "req/s", at_least(100))
    row("p99 latency over the soak", soak.latency_ms(99)[0], "ms")
    row("server CPU per request", _cpu_ms(soak), "ms")
    row("failed requests", soak.failures, "requests", at_most(0), soak.statuses)
    for pid in sorted(before):
        if pid not in after:
            row(f"worker {pid} restarted during the soak", 1, "", at_most(0))
            continue
        row(f"worker {pid}: resident memory before", before[pid] / GIB, "GB", at_most(1.5))
        row(f"worker {pid}: resident memory after", after[pid] / GIB, "GB", at_most(1.5))
        row(f"worker {pid}: peak during the soak", peak[pid] / GIB, "GB", at_most(1.5))
        growth = 100 * (after[pid] - before[pid]) / before[pid]
        row(f"worker {pid}: growth over the soak", growth, "%", at_most(10))


def register_variant(server: Server, source: Path, active: str) -> str:
    """Train a second model (another seed, same cached world) into the service's database."""
    profile = load_profile()
    dataset = read_dataset(default_world(source), profile)
    encoder = LiteEncoder()
    cache = EmbeddingCache(source / "embeddings", encoder)
    config = TrainingConfig(seed=1, epochs=5)
    model = train_model(dataset, profile, encoder, cache, config, progress=False, parent=active)
    engine = make_engine(sqlite_url(server.data_dir / "scanhd.db"))
    try:
        with transaction(session_factory(engine)) as session:
            versions.add_version(session, model.to_bytes(), model.manifest, note="bench variant")
    finally:
        engine.dispose()
    return model.version


def bench_activation(server: Server, bodies: Sequence[Body], source: Path) -> None:
    status, ready = _get(server, "/readyz")
    old = str(json.loads(ready)["model_version"])
    started = time.perf_counter()
    new = register_variant(server, source, old)
    train_s = time.perf_counter() - started
    with measured(server) as summarise:
        run = Load(server, bodies, concurrency=8, count=20_000, time_limit_s=120)
        try:
            time.sleep(2.0)
            sent = time.perf_counter()
            status, answer = _post_json(server, f"/v1/models/{new}/activate", server.admin_key)
            activated = time.perf_counter()
            if status != 200:
                raise RuntimeError(f"activating {new} answered {status}: {answer}")
            time.sleep(8.0)  # every worker follows the active version within 5 s
        finally:
            run.stop()
        summary = summarise(run.join())
    results = summary.results
    old_after = [r for r in results if r.model_version == old and r.started > activated]
    last_old = max((r.started + r.seconds for r in old_after), default=activated)
    tail = [r for r in results if r.started > activated + 6.0]
    section(f"service: activating a second version under load (concurrency 8, {len(results)} req)")
    row("training the second version (seed 1, 5 epochs, cached)", train_s, "s")
    row("POST /v1/models/{version}/activate", 1e3 * (activated - sent), "ms")
    failures = summary.failures
    row("failed requests during the switch", failures, "requests", at_most(0), summary.statuses)
    before = _count(results, old, after=False, moment=sent)
    row("answers by the old version before the activation", before, "answers")
    after = _count(results, new, after=True, moment=activated)
    row("answers by the new version after the activation", after, "answers")
    row("answers by the old version after the activation", len(old_after), "answers")
    row(
        "last answer by the old version after the activation", last_old - activated, "s", at_most(5)
    )
    row("answers by the new version from 6 s after on", _share(tail, new), "%", at_least(100))


def _count(results: Sequence[Result], version: str, *, after: bool, moment: float) -> int:
    """Answers by ``version`` sent after (or before) ``moment``."""
    return sum(
        result.model_version == version and (result.started > moment) == after for result in results
    )


def _share(results: Sequence[Result], version: str) -> float:
    if not results:
        return 0.0
    return 100 * sum(r.model_version == version for r in results) / len(results)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--data-dir", type=Path, default=Path("var"), help="the world and embeddings to reuse"
    )
    parser.add_argument("--soak", type=int, default=10_000, help="requests in the soak")
    parser.add_argument(
        "--scale", type=float, default=1.0, help="multiplies the other phases' request counts"
    )
    arguments = parser.parse_args()
    source = arguments.data_dir
    with tempfile.TemporaryDirectory(prefix="scanhd-bench-") as temporary:
        service_dir = Path(temporary)
        link_shared_data(source, service_dir)
        bodies = request_bodies(default_world(source), 8)
        with running_server(service_dir) as server:
            bench_first_start(server)
            single = bench_latency(server, bodies, arguments.scale)
            bench_stages(single)
            bench_soak(server, bodies, arguments.soak, time_limit_s=SOAK_LIMIT_S)
            bench_activation(server, bodies, source)
            reviewer = create_key(server, "reviewer")
            bench_correction(server, server.cell_key, reviewer, server.admin_key)


if __name__ == "__main__":
    main()
