"""The speed a cell meets: ``/v1/recommend`` against the framework floor, in one run.

A load generator in a process of its own (:mod:`benchmarks.load`: async HTTP, keep-alive
connections) sends the default world's photos with their own instructions, so answers are
flagged for review as often as the default model flags them, and every photo is new to the
service. The same client, with the same bodies, loads a bare FastAPI endpoint taking the same
upload (:mod:`benchmarks.floor`) on the same number of workers, phase for phase, so both meet
the same machine; the service's throughput is printed as a share of the floor's.

``make bench`` runs it inside :mod:`benchmarks.service`; ``python -m benchmarks.cell_path``
runs it alone, on a service of its own started as that one is.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx

from benchmarks.figures import at_least, at_most, percentiles_ms, row, section
from benchmarks.serving import (
    HOST,
    WORKERS,
    Server,
    free_port,
    fresh_service_dir,
    listening_pids,
    running_server,
    speed_arguments,
    worker_processes,
)
from flywheel.synth.world import default_world

CONCURRENCIES = (1, 8, 32)
PAIRS = 64
"""Distinct (photo, instruction) pairs of the default world, spread over its manifest."""
STAGES = ("decode", "encode", "inference", "storage")
FLOOR_START_S = 60.0
ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Phase:
    """One load of one server at one concurrency (a :class:`benchmarks.load.Outcome`)."""

    concurrency: int
    wall_s: float
    client_cpu_s: float
    server_cpu_s: float
    worker_cpu_s: float
    """CPU time of ``scanhd worker`` meanwhile: the checks and retrains it runs share the
    web workers' cores."""
    seconds: list[float]
    statuses: list[int]
    flagged: list[bool]
    answered_seconds: list[float]
    retry_after: int
    stages_ms: dict[str, float]

    @property
    def answered(self) -> int:
        return self.statuses.count(200)

    @property
    def throughput(self) -> float:
        """Answered (200) requests per second."""
        return self.answered / self.wall_s

    @property
    def shed(self) -> int:
        return self.statuses.count(503)

    @property
    def failures(self) -> Counter[int]:
        """Answers that are neither a recommendation nor a shed request, by status."""
        return Counter(status for status in self.statuses if status not in (200, 503))

    def flagged_extra_ms(self) -> float:
        """Median latency of the answers flagged for review less that of the others."""
        by_flag: dict[bool, list[float]] = {True: [], False: []}
        for flagged, seconds in zip(self.flagged, self.answered_seconds, strict=True):
            by_flag[flagged].append(seconds)
        if not by_flag[True] or not by_flag[False]:
            return 0.0
        return percentiles_ms(by_flag[True], [50])[0] - percentiles_ms(by_flag[False], [50])[0]

    def accepted_ms(self, *quantiles: float) -> list[float]:
        accepted = [
            s for s, status in zip(self.seconds, self.statuses, strict=True) if status == 200
        ]
        return percentiles_ms(accepted or [0.0], quantiles)


def cell_pairs(world: Path, count: int) -> list[tuple[str, str]]:
    """``count`` (photo path, instruction) pairs evenly spread over the world's manifest."""
    lines = (world / "manifest.jsonl").read_text(encoding="utf-8").splitlines()
    step = max(1, len(lines) // count)
    samples = [json.loads(line) for line in lines[::step][:count]]
    return [(str(world / sample["image"]), sample["instruction"]) for sample in samples]


def load(
    url: str,
    key: str,
    concurrency: int,
    seconds: float,
    pairs: Sequence[tuple[str, str]],
    server_pids: Sequence[int],
    worker_pids: Sequence[int] = (),
) -> Phase:
    """One phase of :mod:`benchmarks.load` in its own process, with the CPU time of the server
    processes (the supervisor's is negligible beside its workers') and of ``worker_pids``."""
    plan = {"url": url, "key": key, "concurrency": concurrency, "seconds": seconds, "pairs": pairs}
    before, worker_before = cpu_seconds(server_pids), cpu_seconds(worker_pids)
    done = subprocess.run(
        [sys.executable, "-m", "benchmarks.load"],
        input=json.dumps(plan),
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
        timeout=seconds + 120,
    )
    outcome: dict[str, Any] = json.loads(done.stdout)
    return Phase(
        concurrency=concurrency,
        server_cpu_s=cpu_seconds(server_pids) - before,
        worker_cpu_s=cpu_seconds(worker_pids) - worker_before,
        **outcome,
    )


def cpu_seconds(pids: Sequence[int]) -> float:
    """User plus system CPU time the processes have used so far."""
    total = 0
    for pid in pids:
        with contextlib.suppress(OSError):
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])  # utime, stime (fields 14 and 15)
    return total / os.sysconf("SC_CLK_TCK")


@contextlib.contextmanager
def floor_server(port: int, workers: int, log_dir: Path) -> Iterator[str]:
    """``benchmarks.floor`` under uvicorn with ``workers`` workers; yields its URL."""
    log = (log_dir / "floor.log").open("w")
    process = subprocess.Popen(
        [
            *(sys.executable, "-m", "uvicorn", "benchmarks.floor:create_app", "--factory"),
            *("--host", HOST, "--port", str(port), "--workers", str(workers), "--no-access-log"),
        ],
        cwd=ROOT,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    url = f"http://{HOST}:{port}"
    try:
        deadline = time.monotonic() + FLOOR_START_S
        while time.monotonic() < deadline:
            if process.poll() is not None:
                raise RuntimeError(f"the floor server exited, see {log_dir / 'floor.log'}")
            with contextlib.suppress(httpx.HTTPError):
                if httpx.get(f"{url}/docs", timeout=1).status_code == 200:
                    break
            time.sleep(0.2)
        # Every worker started: each holds the listening socket beside the supervisor.
        while len(listening_pids(port)) < workers + 1 and time.monotonic() < deadline:
            time.sleep(0.2)
        yield url
    finally:
        process.terminate()
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, 9)
            process.wait(timeout=30)
        log.close()


def bench_cell_path(
    service_url: str,
    service_port: int,
    cell_key: str,
    floor_port: int,
    workers: int,
    world: Path,
    log_dir: Path,
    seconds: float,
    worker_pids: Sequence[int] = (),
) -> None:
    pairs = cell_pairs(world, PAIRS)
    service_pids = listening_pids(service_port)
    load(service_url, cell_key, 8, min(seconds, 10.0), pairs, service_pids)  # warm-up
    phases: dict[str, dict[int, Phase]] = {"service": {}, "floor": {}}
    with floor_server(floor_port, workers, log_dir) as floor_url:
        floor_pids = listening_pids(floor_port)
        load(floor_url, "", 8, min(seconds, 5.0), pairs, floor_pids)  # warm-up
        for concurrency in CONCURRENCIES:  # interleaved, so both meet the same machine
            phases["floor"][concurrency] = load(
                floor_url, "", concurrency, seconds, pairs, floor_pids
            )
            phases["service"][concurrency] = load(
                service_url, cell_key, concurrency, seconds, pairs, service_pids, worker_pids
            )
    report(phases, workers)


def report(phases: dict[str, dict[int, Phase]], workers: int) -> None:
    section(
        f"service: the path a cell takes ({workers} workers, lite encoder, load generator in "
        "its own process, new photo per request)"
    )
    for concurrency in CONCURRENCIES:
        service, floor = phases["service"][concurrency], phases["floor"][concurrency]
        name = f"concurrency {concurrency}"
        ratio = service.throughput / floor.throughput if floor.throughput else 0.0
        row(f"{name}: throughput", service.throughput, "req/s")
        row(f"{name}: floor (bare FastAPI, same upload)", floor.throughput, "req/s")
        row(
            f"{name}: share of the floor",
            ratio,
            "",
            at_least(0.4) if concurrency == 8 else None,
        )
        p50, p99 = service.accepted_ms(50, 99)
        row(f"{name}: p50 latency (accepted)", p50, "ms", at_most(12) if concurrency == 1 else None)
        row(
            f"{name}: p99 latency (accepted)",
            p99,
            "ms",
            at_most(250) if concurrency == 32 else None,
        )
        floor_p50, floor_p99 = floor.accepted_ms(50, 99)
        row(f"{name}: floor p50 / p99", floor_p50, "ms", note=f"p99 {floor_p99:.1f} ms")
        total = max(1, len(service.statuses))
        note = f"{service.shed} of {total}, {service.retry_after} with Retry-After"
        row(f"{name}: shed (503 overloaded)", 100 * service.shed / total, "%", note=note)
        failures = service.failures
        note = ", ".join(f"{count} x {status or 'no answer'}" for status, count in failures.items())
        row(f"{name}: failed requests", sum(failures.values()), "requests", at_most(0), note)
        flagged = 100 * sum(service.flagged) / max(1, len(service.flagged))
        row(f"{name}: answers flagged for review", flagged, "%")
        row(
            f"{name}: a flagged answer's extra latency (p50 less unflagged p50)",
            service.flagged_extra_ms(),
            "ms",
            at_most(1) if concurrency == 1 else None,
            note="review checks run in scanhd worker, off the request",
        )
        row(
            f"{name}: server CPU per answer",
            1e3 * service.server_cpu_s / max(1, service.answered),
            "ms",
        )
        row(
            f"{name}: scanhd worker CPU per answer",
            1e3 * service.worker_cpu_s / max(1, service.answered),
            "ms",
            note="checks and retrains, on the same cores",
        )
        row(f"{name}: client CPU per request", 1e3 * service.client_cpu_s / total, "ms")
    single = phases["service"][1]
    for stage in STAGES:
        mean = single.stages_ms.get(stage, 0.0) / max(1, single.answered)
        row(f"concurrency 1: {stage} (Server-Timing)", mean, "ms")


def bench_cell_path_of(
    server: Server, source: Path, service_dir: Path, phase_seconds: float
) -> None:
    """:func:`bench_cell_path` against ``server``, its floor on a free port beside it."""
    bench_cell_path(
        server.url,
        server.port,
        server.cell_key,
        free_port(),
        WORKERS,
        default_world(source),
        service_dir,
        phase_seconds,
        worker_processes(server),
    )


def main() -> None:
    arguments = speed_arguments(__doc__)
    with (
        fresh_service_dir(arguments.data_dir) as service_dir,
        running_server(service_dir) as server,
    ):
        bench_cell_path_of(server, arguments.data_dir, service_dir, arguments.phase_seconds)


if __name__ == "__main__":
    main()
