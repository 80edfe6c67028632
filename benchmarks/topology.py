"""The production topology: API replicas on one PostgreSQL and one ``scanhd worker`` beside them.

``python -m benchmarks.topology`` (run by ``make bench``) starts a PostgreSQL server of its own
(:mod:`tests.postgres`), replica A (``scanhd serve --workers 2``, the first start), replica B
(``scanhd serve``, one web worker) and one ``scanhd worker``, each replica with
``SCANHD_RUN_WORKER=false`` and a data dir of its own, and measures from outside, on loopback:

1. the delay from a revise verdict given on B to both replicas serving the model that learned it
   (``GET /readyz`` model version), its median and max over ``--verdicts`` verdicts from the
   worker's start on, against 2 s;
2. ``/v1/recommend`` p50/p99 on A at concurrency 8 with the worker idle, then while a full
   retrain runs in the worker (only while its job is ``running``; a worker started again
   without the retrain trigger), and the ratio of the p99s against "at most 2x".
"""

from __future__ import annotations

import argparse
import contextlib
import http.client
import itertools
import json
import os
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from tqdm import tqdm

from app.worker.loop import POLL_S
from benchmarks.cell_path import PAIRS, cell_pairs
from benchmarks.figures import at_most, percentiles_ms, row, section
from benchmarks.load import CONTENT_TYPE, multipart, numbered
from benchmarks.serving import (
    Server,
    create_key,
    link_shared_data,
    post_json,
    running_server,
)
from benchmarks.traffic import Answer, Traffic, describe_failures, failures
from flywheel.store.vocabulary import Split
from flywheel.synth.world import default_world
from scanhd.profile import load_profile
from tests.app.service.server_process import ServerProcess, serving
from tests.app.service.worker_process import start_worker
from tests.canonical import add_canonical_samples_at, another_level
from tests.postgres import find_binaries
from tests.postgres import running_server as running_postgres
from tests.processes import stop

CONCURRENCY = 8
NO_FEEDBACK = 10**9
"""``feedback_every`` of a load that sends recommends only."""
TOLERANCE_POINTS = "100"
"""Every candidate is promoted, so the delay measured is the flywheel's, not a scoring verdict."""
LEARNED_WITHIN_S = 300.0
"""Give up waiting for the verdict's model after this (a miss, printed as such)."""
POLL_EVERY_S = 0.05
VERDICTS = 10
"""Verdicts of the delay's median and max."""
VERDICT_PAUSE_S = 2.0
"""Between one verdict served and the next given: a reviewer's pace, which leaves the
consistency reference's refit that each verdict makes due running beside the next."""
WARM_UP_S = 10.0
"""Load before the first phase: every web worker has loaded all it loads lazily."""


@dataclass(frozen=True)
class Topology:
    url: str
    """The PostgreSQL database every process shares."""
    a: Server
    """Replica A, two web workers: the first start, and the load's target."""
    b: ServerProcess
    """Replica B, one web worker."""
    worker: subprocess.Popen[bytes]
    """The one ``scanhd worker``."""


def replica_settings(url: str) -> dict[str, str]:
    return {
        "SCANHD_DATABASE_URL": url,
        "SCANHD_RUN_WORKER": "false",
    }


def request(
    port: int, method: str, path: str, key: str | None = None, body: dict[str, Any] | None = None
) -> tuple[int, dict[str, Any]]:
    """One JSON request to the replica on ``port``; status 0 when it did not answer."""
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    try:
        headers = {"Content-Type": "application/json"} | ({"X-API-Key": key} if key else {})
        connection.request(method, path, body=json.dumps(body) if body else None, headers=headers)
        response = connection.getresponse()
        return response.status, json.loads(response.read() or b"{}")
    except (OSError, http.client.HTTPException, json.JSONDecodeError):
        return 0, {}
    finally:
        connection.close()


def model_version(port: int) -> str:
    return str(request(port, "GET", "/readyz")[1].get("model_version"))


def saturated_review_item(a: Server, photo: bytes, instruction: str) -> dict[str, Any]:
    """Recommend on A, report the scan saturated (which queues it); -> the open review item."""
    connection = a.connection()
    try:
        headers = {"X-API-Key": a.cell_key, "Content-Type": CONTENT_TYPE}
        connection.request("POST", "/v1/recommend", multipart(photo, instruction), headers)
        response = connection.getresponse()
        answer = json.loads(response.read())
        if response.status != 200:
            raise RuntimeError(f"recommend answered {response.status}: {answer}")
    finally:
        connection.close()
    used = {name: choice["value"] for name, choice in answer["parameters"].items()}
    status, feedback = post_json(
        a,
        "/v1/feedback",
        a.cell_key,
        {
            "recommendation_id": answer["recommendation_id"],
            "parameters_used": used,
            "outcome": "saturated",
        },
    )
    if status != 201:
        raise RuntimeError(f"feedback answered {status}: {feedback}")
    reviewer = create_key(a, "reviewer")
    _, queue = request(a.port, "GET", "/v1/review/queue?limit=200", reviewer)
    [item] = [
        entry
        for entry in queue["data"]
        if (entry["sample"] or {}).get("id") == feedback["sample_id"]
    ]
    return {**item, "reviewer": reviewer}


@dataclass(frozen=True)
class VerdictServed:
    delay_s: float
    """From sending the verdict to B until A and B both serve the model that learned it."""
    answered_s: float
    """Until B answered the verdict."""
    job: dict[str, Any] | None
    """The retrain job that made the served model, if found."""
    rounds: int
    """Review rounds until the revision was canonical (2: the checks sent it back once)."""


def give_verdict(
    b: ServerProcess, item_id: str, reviewer: str, verdict: dict[str, Any]
) -> tuple[dict[str, Any], float]:
    """Claim the item on B and give it ``verdict``; -> the answer and the seconds it took."""
    status, claimed = request(b.port, "POST", f"/v1/review/{item_id}/claim", reviewer)
    if status != 200:
        raise RuntimeError(f"claim answered {status}: {claimed}")
    sent = time.monotonic()
    status, given = request(b.port, "POST", f"/v1/review/{item_id}/verdict", reviewer, verdict)
    if status != 200:
        raise RuntimeError(f"verdict answered {status}: {given}")
    return given, time.monotonic() - sent


def verdict_served(a: Server, b: ServerProcess, world: Path, number: int) -> VerdictServed:
    """A revise verdict on B (of a photo made new by ``number``), until A and B both serve a
    model other than the one before. A revision the checks send back for another round (once
    the consistency reference disagrees with its level) is accepted there: the delay runs from
    the verdict that made it canonical."""
    [(path, instruction)] = cell_pairs(world, 1)
    item = saturated_review_item(a, numbered(Path(path).read_bytes(), -1 - number), instruction)
    reviewer = item["reviewer"]
    parameters = dict(item["sample"]["parameters"])
    parameters["exposure_time"] = another_level(
        load_profile(), "exposure_time", parameters["exposure_time"]
    )
    before = model_version(a.port)
    verdict = {"decision": "revise", "parameters": parameters}
    given, answered_s = give_verdict(b, item["id"], reviewer, verdict)
    sent = time.monotonic() - answered_s
    rounds = 1
    while given.get("requeued_item_id"):
        given, answered_s = give_verdict(
            b, given["requeued_item_id"], reviewer, {"decision": "accept"}
        )
        sent, rounds = time.monotonic() - answered_s, rounds + 1

    def served_by_both() -> bool:
        version = model_version(a.port)
        return version not in (before, "None") and model_version(b.port) == version

    waited = _wait(served_by_both, LEARNED_WITHIN_S, "verdict -> served by both")
    delay = time.monotonic() - sent if waited is not None else LEARNED_WITHIN_S
    served = model_version(a.port)
    _, jobs = request(a.port, "GET", "/v1/models/retrain?limit=20", a.admin_key)
    found = [job for job in jobs.get("data", []) if job["candidate_version"] == served]
    return VerdictServed(delay, answered_s, found[0] if found else None, rounds)


def bench_verdict_served(a: Server, b: ServerProcess, world: Path, verdicts: int) -> None:
    """``verdicts`` revise verdicts on B, one after the other at a reviewer's pace, from the
    worker's start on (its first retrain included)."""
    results = []
    for number in tqdm(range(verdicts), desc="verdicts", leave=False):
        results.append(verdict_served(a, b, world, number))
        time.sleep(VERDICT_PAUSE_S)
    delays = [result.delay_s for result in results]
    runs = [_ran_s(result.job) for result in results if result.job and result.job["finished_at"]]
    section(
        "topology: verdict to served, 2 replicas on one PostgreSQL + 1 scanhd worker, "
        f"{verdicts} verdicts"
    )
    row(
        "revise verdict sent to B -> A and B serve its model: median",
        statistics.median(delays),
        "s",
        at_most(2),
        "the incremental retrain itself: the worker and each web worker's model follower are "
        f"woken by NOTIFY (their polls, {POLL_S:g} s and SCANHD_MODEL_POLL_SECONDS, the fallback)",
    )
    again = sum(result.rounds > 1 for result in results)
    row(
        "  max",
        max(delays),
        "s",
        at_most(2),
        f"the first: {delays[0]:.3f} s; {again} revisions sent back by the checks and accepted",
    )
    row(
        "  of which B answered the verdict: median",
        statistics.median(result.answered_s for result in results),
        "s",
    )
    if runs:
        row(
            "  of which the worker's retrain job ran: median",
            statistics.median(runs),
            "s",
            note=f"max {max(runs):.3f} s, the first {runs[0]:.3f} s",
        )


def _ran_s(job: dict[str, Any]) -> float:
    ran = datetime.fromisoformat(job["finished_at"]) - datetime.fromisoformat(job["started_at"])
    return ran.total_seconds()


def training_photos(world: Path, count: int, directory: Path) -> list[Path]:
    """``count`` photos of the world, each numbered so its bytes are new: a full retrain has to
    embed every one (the world's own photos are in the embedding cache)."""
    pairs = cell_pairs(world, PAIRS)
    directory.mkdir()
    photos = []
    for number in range(count):
        source = Path(pairs[number % len(pairs)][0]).read_bytes()
        photo = directory / f"train-{number}.jpg"
        photo.write_bytes(numbered(source, 10**6 + number))
        photos.append(photo)
    return photos


def bench_recommend_during_retrain(
    a: Server,
    worker: subprocess.Popen[bytes],
    url: str,
    world: Path,
    photos: Sequence[Path],
    phase_s: float,
) -> None:
    pairs = cell_pairs(world, PAIRS)
    numbers = itertools.count()

    def load() -> Traffic:
        return Traffic(
            a.port,
            a.cell_key,
            pairs,
            concurrency=CONCURRENCY,
            feedback_every=NO_FEEDBACK,
            numbers=numbers,
        ).start()

    warm_up = load()
    _progress(_after(WARM_UP_S), WARM_UP_S, "warm-up")
    warm_up.stop()
    idle = load()
    started = time.monotonic()
    idle_cpu = cpu_seconds(worker)
    _progress(_after(phase_s), phase_s, "worker idle")
    idle_answers = idle.stop()
    idle_cpu = (cpu_seconds(worker) - idle_cpu) / (time.monotonic() - started)

    add_canonical_samples_at(url, list(photos), Split.TRAIN)
    status, queued = post_json(a, "/v1/models/retrain", a.admin_key, {"kind": "full"})
    if status != 202:
        raise RuntimeError(f"retrain answered {status}: {queued}")
    busy = load()

    def job_status() -> str:
        return str(
            request(a.port, "GET", f"/v1/models/retrain/{queued['id']}", a.admin_key)[1].get(
                "status"
            )
        )

    _wait(lambda: job_status() != "queued", 120, "the worker claims the retrain")
    running_from = time.monotonic()
    busy_cpu = cpu_seconds(worker)
    _progress(
        lambda: job_status() != "running" or time.monotonic() - running_from >= phase_s,
        phase_s,
        "full retrain running",
    )
    running_until = time.monotonic()
    busy_cpu = (cpu_seconds(worker) - busy_cpu) / (running_until - running_from)
    still_running = job_status() == "running"
    busy_answers = [
        answer
        for answer in busy.stop()
        if running_from <= answer.sent_at and answer.sent_at + answer.seconds <= running_until
    ]

    section(f"topology: /v1/recommend on replica A at concurrency {CONCURRENCY}, PostgreSQL")
    idle_p99 = _latency_rows("worker idle", idle_answers, idle_cpu)
    busy_p99 = _latency_rows("full retrain in scanhd worker", busy_answers, busy_cpu)
    row(
        "p99 during the retrain / p99 idle",
        busy_p99 / idle_p99 if idle_p99 else 0.0,
        "x",
        at_most(2),
        f"{running_until - running_from:.0f} s of the retrain measured, "
        f"{len(photos)} new training photos"
        + ("" if still_running else "; the retrain ended before the window did"),
    )


def _latency_rows(name: str, answers: Sequence[Answer], worker_cores: float) -> float:
    recommends = [answer for answer in answers if answer.kind == "recommend"]
    good = [answer.seconds for answer in recommends if answer.ok]
    p50, p99 = percentiles_ms(good or [0.0], (50, 99))
    row(f"{name}: p50", p50, "ms", note=f"{len(good)} answers")
    row(f"{name}: p99", p99, "ms")
    failed = failures(recommends)
    note = describe_failures(failed) if failed else ""
    row(f"{name}: failed requests", sum(failed.values()), "", at_most(0), note)
    row(f"{name}: scanhd worker's CPU", worker_cores, "cores")
    return p99


def cpu_seconds(process: subprocess.Popen[bytes]) -> float:
    """User and system CPU of ``process`` so far (its threads included)."""
    fields = Path(f"/proc/{process.pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _after(seconds: float) -> Callable[[], bool]:
    started = time.monotonic()
    return lambda: time.monotonic() - started >= seconds


def _wait(done: Callable[[], bool], timeout_s: float, what: str) -> float | None:
    """Poll ``done()`` until it holds; -> the seconds it took, None after ``timeout_s``."""
    started = time.monotonic()
    while not done():
        if time.monotonic() - started > timeout_s:
            print(f"  ({what}: not within {timeout_s:g} s)")
            return None
        time.sleep(POLL_EVERY_S)
    return time.monotonic() - started


def _progress(done: Callable[[], bool], total_s: float, what: str) -> None:
    """Wait for ``done()`` with a bar of the seconds elapsed out of ``total_s``."""
    started = time.monotonic()
    with tqdm(total=round(total_s), desc=what, unit="s", leave=False) as bar:
        while not done():
            time.sleep(0.2)
            bar.update(min(round(total_s), int(time.monotonic() - started)) - bar.n)


@contextlib.contextmanager
def topology(source: Path, directory: Path) -> Iterator[Topology]:
    """PostgreSQL, replica A (the first start), replica B and one ``scanhd worker``."""
    binaries = find_binaries()
    if binaries is None:
        raise RuntimeError("PostgreSQL is not installed (apt-get install postgresql)")
    with running_postgres(binaries) as postgres, contextlib.ExitStack() as stack:
        url = postgres.create_database()
        dirs = {name: directory / name for name in ("a", "b", "worker")}
        for path in dirs.values():
            path.mkdir()
            link_shared_data(source, path)
        a = stack.enter_context(running_server(dirs["a"], replica_settings(url)))
        b = stack.enter_context(serving(url, dirs["b"], directory / "b.log"))
        worker = start_worker(
            url, dirs["worker"], directory / "worker.log", retrain_tolerance_points=TOLERANCE_POINTS
        )
        stack.callback(stop, worker)
        yield Topology(url, a, b, worker)


@contextlib.contextmanager
def retrain_on_request_only(
    running: Topology, directory: Path
) -> Iterator[subprocess.Popen[bytes]]:
    """The worker replaced by one without the retrain trigger: the training samples the load
    phase adds would otherwise queue an incremental retrain (which learns them at the web
    workers' priority) before the full one the phase requests."""
    stop(running.worker)
    worker = start_worker(
        running.url,
        directory / "worker",
        directory / "worker-on-request.log",
        retrain_tolerance_points=TOLERANCE_POINTS,
        retrain_after_samples=0,
    )
    try:
        yield worker
    finally:
        stop(worker)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--data-dir", type=Path, default=Path("var"), help="the world and embeddings to reuse"
    )
    parser.add_argument(
        "--phase-seconds", type=float, default=30.0, help="length of each recommend phase"
    )
    parser.add_argument(
        "--verdicts", type=int, default=VERDICTS, help="verdicts of the delay's median and max"
    )
    parser.add_argument(
        "--train-photos",
        type=int,
        default=600,
        help="new training samples, so the full retrain outlasts the measured phase",
    )
    arguments = parser.parse_args()
    os.environ.update(HF_HUB_OFFLINE="1", TRANSFORMERS_OFFLINE="1")  # the worker inherits them
    world = default_world(arguments.data_dir)
    with tempfile.TemporaryDirectory(prefix="scanhd-topology-") as temporary:
        directory = Path(temporary)
        photos = training_photos(world, arguments.train_photos, directory / "train")
        with topology(arguments.data_dir, directory) as running:
            print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
            bench_verdict_served(running.a, running.b, world, arguments.verdicts)
            with retrain_on_request_only(running, directory) as worker:
                bench_recommend_during_retrain(
                    running.a, worker, running.url, world, photos, arguments.phase_seconds
                )
            print(f"load average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
