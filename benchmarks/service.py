"""Benchmark of the HTTP service: a real ``scanhd serve --workers 2`` under a real HTTP load.

Run with ``make bench`` (after the core benchmark). The service runs as a subprocess on a free
loopback port with its own temporary data directory and SQLite database; the default world
and the embedding cache are linked in from ``--data-dir`` (the core benchmark's, ``var``), so
nothing is generated twice. Printed beside their targets:

- first start (migrate, train the default model from cached embeddings, start the workers);
- the path a cell takes (:mod:`benchmarks.cell_path`): the service against a bare FastAPI
  endpoint taking the same upload on the same workers, at concurrency 1, 8 and 32, with the
  ratio, the shed share and the CPU per answer;
- activating a second model version while a threaded keep-alive load runs: no failed request,
  and every worker answers with the new version within 5 s;
- a reviewer's correction through the API until the retrained model answers with it.

The soak (memory per worker, every stored row accounted for) is :mod:`benchmarks.soak`.
"""

from __future__ import annotations

import contextlib
import http.client
import itertools
import json
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from benchmarks.cell_path import bench_cell_path_of, cpu_seconds
from benchmarks.figures import at_least, at_most, percentiles_ms, row, section
from benchmarks.flywheel import bench_correction
from benchmarks.serving import (
    HOST,
    WORKERS,
    Server,
    create_key,
    fresh_service_dir,
    get,
    post_json,
    running_server,
    speed_arguments,
)
from flywheel.models import train_model
from flywheel.store import versions
from flywheel.store.database import make_engine, session_factory, sqlite_url, transaction
from flywheel.synth.world import default_world
from scanhd.dataset import read_dataset
from scanhd.encoders.cache import EmbeddingCache
from scanhd.encoders.lite import LiteEncoder
from scanhd.profile import load_profile
from scanhd.training import TrainingConfig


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

    def wait(self, every_s: float = 0.5) -> Load:
        """Until the load ends by itself, checking every ``every_s`` seconds."""
        while self.running():
            time.sleep(every_s)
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


def bench_first_start(server: Server) -> None:
    section(f"service: first start ({WORKERS} workers, lite encoder, cached world embeddings)")
    row("migrate, train and register the default model", server.prepared_s, "s")
    row("until every worker is ready", server.ready_s, "s")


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
    status, ready = get(server, "/readyz")
    old = str(json.loads(ready)["model_version"])
    started = time.perf_counter()
    new = register_variant(server, source, old)
    train_s = time.perf_counter() - started
    with measured(server) as summarise:
        run = Load(server, bodies, concurrency=8, count=20_000, time_limit_s=120)
        try:
            time.sleep(2.0)
            sent = time.perf_counter()
            status, answer = post_json(server, f"/v1/models/{new}/activate", server.admin_key)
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
    arguments = speed_arguments(__doc__)
    source = arguments.data_dir
    with fresh_service_dir(source) as service_dir:
        bodies = request_bodies(default_world(source), 8)
        with running_server(service_dir) as server:
            bench_first_start(server)
            bench_cell_path_of(server, source, service_dir, arguments.phase_seconds)
            bench_activation(server, bodies, source)
            reviewer = create_key(server, "reviewer")
            bench_correction(server, server.cell_key, reviewer, server.admin_key)


if __name__ == "__main__":
    main()
