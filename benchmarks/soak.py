"""The soak: ``scanhd serve --workers 2`` under a cell's traffic for a long while.

``python -m benchmarks.soak [--minutes 30]`` (run by ``make bench``) loads a fresh service on
SQLite at concurrency 8 with recommends, feedback on every tenth answer
(:mod:`benchmarks.traffic`) and a retrain requested every 5 minutes through the API (the
automatic trigger is off, so the retrains are these). Printed beside their targets: resident
memory of each worker after a warm-up (until every worker holds the checks' first reference), at
the end (flat within 10%) and over the second half, the requests that failed (none), the
retrains and how they ended, and every stored row accounted for
(:mod:`benchmarks.accounting`): what the load was told was stored against what the database holds.
The memory series sampled every 5 s goes to ``--out`` (``memory.csv``, ``memory.png``:
:mod:`benchmarks.memory_series`).
"""

from __future__ import annotations

import argparse
import itertools
import json
import re
import tempfile
import time
from collections import Counter
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path

from benchmarks.accounting import account_rows, lost_rows, read_stored
from benchmarks.cell_path import PAIRS, cell_pairs
from benchmarks.figures import at_most, percentiles_ms, row, section
from benchmarks.memory_series import MemorySeries
from benchmarks.serving import (
    GIB,
    WORKERS,
    Server,
    link_shared_data,
    post_json,
    rss_bytes,
    running_server,
)
from benchmarks.traffic import Answer, Traffic, describe_failures, failures
from flywheel.store.database import sqlite_url
from flywheel.synth.world import default_world

CONCURRENCY = 8
FEEDBACK_EVERY = 10
"""Feedback on one answer in ten."""
WARM_UP_S = 30.0
"""Load before the first memory reading, and at least until every worker has loaded the checks'
first reference, so that the reading is taken once each holds all it loads after its start."""
REFERENCE_WAIT_S = 300.0
REFERENCE_IN_USE = re.compile(r"consistency reference \d+ in use")
SAMPLE_EVERY_S = 5.0


def soak(
    server: Server, world: Path, minutes: float, retrain_every_s: float, out_dir: Path
) -> None:
    pairs = cell_pairs(world, PAIRS)
    numbers = itertools.count()  # shared, so no photo of the soak repeats one of the warm-up

    def cell_traffic() -> Traffic:
        return Traffic(
            server.port,
            server.cell_key,
            pairs,
            concurrency=CONCURRENCY,
            feedback_every=FEEDBACK_EVERY,
            numbers=numbers,
        )

    warm = cell_traffic().start()
    time.sleep(WARM_UP_S)
    warm_up_s = WARM_UP_S + wait_for_references(server)
    warm_answers = warm.stop()
    before = {pid: rss_bytes(pid) for pid in server.worker_pids()}
    series = MemorySeries()
    series.add(0.0, before)
    traffic = cell_traffic().start()
    started = time.monotonic()
    started_at = time.time()
    end = started + 60 * minutes
    retrains: Counter[int] = Counter()
    next_retrain = started + retrain_every_s
    while (now := time.monotonic()) < end:
        if now >= next_retrain:
            status, _ = post_json(server, "/v1/models/retrain", server.admin_key)
            retrains[status] += 1  # 202 started, 409 one was still running
            next_retrain += retrain_every_s
        series.add(now - started, {pid: rss_bytes(pid) for pid in server.worker_pids()})
        time.sleep(min(SAMPLE_EVERY_S, max(0.0, end - time.monotonic())))
    answers = traffic.stop()
    wall_s = time.monotonic() - started
    after = {pid: rss_bytes(pid) for pid in server.worker_pids()}
    series.add(wall_s, after)
    jobs = _retrain_jobs(server)
    series.promotions_s = sorted(
        datetime.fromisoformat(str(job["finished_at"])).timestamp() - started_at
        for job in jobs
        if job["promoted"] and job["finished_at"]
    )
    report(server, [*warm_answers, *answers], answers, wall_s, retrains, jobs, series, warm_up_s)
    table, plot = series.write(out_dir)
    print(f"memory series: {table}, {plot}")


def wait_for_references(server: Server) -> float:
    """Seconds until every web worker has logged a consistency reference in use: ``scanhd
    worker`` fits the first one after its start (about 60 MB, loaded by each worker, some 50 s
    after the start under this load)."""
    started = time.monotonic()
    while len(REFERENCE_IN_USE.findall(server.log_path.read_text(errors="replace"))) < WORKERS:
        if time.monotonic() - started > REFERENCE_WAIT_S:
            raise RuntimeError(f"no consistency reference in use after {REFERENCE_WAIT_S:.0f} s")
        time.sleep(1.0)
    return time.monotonic() - started


def report(
    server: Server,
    every: Sequence[Answer],
    soaked: Sequence[Answer],
    wall_s: float,
    retrains: Counter[int],
    jobs: list[dict[str, object]],
    series: MemorySeries,
    warm_up_s: float,
) -> None:
    recommends = [answer for answer in soaked if answer.kind == "recommend"]
    minutes = wall_s / 60
    section(
        f"soak: {minutes:.1f} min at concurrency {CONCURRENCY}, {WORKERS} workers, SQLite, "
        f"feedback on 1 answer in {FEEDBACK_EVERY}"
    )
    note = "until every worker held the checks' reference"
    row("warm-up before the first memory reading", warm_up_s, "s", note=note)
    row("requests (recommend and feedback)", len(soaked), "requests")
    row("recommend throughput", sum(a.ok for a in recommends) / wall_s, "req/s")
    p50, p99 = percentiles_ms([a.seconds for a in recommends if a.ok] or [0.0], (50, 99))
    row("recommend p50 latency", p50, "ms")
    row("recommend p99 latency", p99, "ms")
    failed = failures(soaked)
    note = describe_failures(failed)
    row("failed requests", sum(failed.values()), "requests", at_most(0), note)
    started = retrains[202]
    note = f"{retrains[409]} refused 409 while one ran" if retrains[409] else ""
    row("retrains requested (one per interval)", started, "retrains", note=note)
    for status, count in sorted(Counter(job["status"] for job in jobs).items()):
        row(f"retrain jobs {status}", count, "jobs")
    before, after = series.readings[0][1], series.readings[-1][1]
    peak = {pid: max(r.get(pid, 0) for _, r in series.readings) for pid in series.pids()}
    for pid in sorted(before):
        if pid not in after:
            row(f"worker {pid} replaced during the soak", 1, "", at_most(0))
            continue
        row(f"worker {pid}: resident memory at start", before[pid] / GIB, "GB", at_most(1.5))
        row(f"worker {pid}: resident memory at end", after[pid] / GIB, "GB", at_most(1.5))
        row(f"worker {pid}: peak during the soak", peak[pid] / GIB, "GB", at_most(1.5))
        row(f"worker {pid}: end / start", after[pid] / before[pid], "", at_most(1.1))
        row(f"worker {pid}: end / middle", series.second_half_growth(pid) or 0.0, "")
    stored = read_stored(sqlite_url(server.data_dir / "scanhd.db"), server.data_dir / "photos")
    accounts = account_rows(every, stored)
    section("soak: every stored row accounted for (warm-up included)")
    for entry in accounts:
        note = f"{entry.unconfirmed} stored without a 2xx answer" if entry.unconfirmed else ""
        row(f"{entry.name}: confirmed by a 2xx answer", entry.confirmed, "rows")
        row(f"{entry.name}: in the database", entry.stored, "rows", note=note)
        row(f"{entry.name}: confirmed but missing", len(entry.lost), "rows", at_most(0))
    missing_files = len(stored.photos_without_file)
    row("recommendations whose photo file is missing", missing_files, "rows", at_most(0))
    row("rows lost in all", lost_rows(accounts, stored), "rows", at_most(0))


def _retrain_jobs(server: Server) -> list[dict[str, object]]:
    connection = server.connection()
    try:
        connection.request(
            "GET", "/v1/models/retrain?limit=200", headers={"X-API-Key": server.admin_key}
        )
        jobs: list[dict[str, object]] = json.loads(connection.getresponse().read())["data"]
        return jobs
    finally:
        connection.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--data-dir", type=Path, default=Path("var"), help="the world and embeddings to reuse"
    )
    parser.add_argument("--minutes", type=float, default=30.0, help="length of the soak")
    parser.add_argument(
        "--retrain-every-minutes", type=float, default=5.0, help="retrain requested this often"
    )
    parser.add_argument(
        "--out", type=Path, default=Path("reports/soak"), help="where the memory series goes"
    )
    arguments = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="scanhd-soak-") as temporary:
        service_dir = Path(temporary)
        link_shared_data(arguments.data_dir, service_dir)
        settings = {"SCANHD_RETRAIN_AFTER_SAMPLES": "0"}  # the soak's retrains only
        with running_server(service_dir, settings) as server:
            soak(
                server,
                default_world(arguments.data_dir),
                arguments.minutes,
                60 * arguments.retrain_every_minutes,
                arguments.out,
            )


if __name__ == "__main__":
    main()
