"""Faults under load: what a cell sees when a process dies, the database stops or the disk fills.

``python -m benchmarks.chaos`` (``make chaos``; not part of CI: it kills processes, stops a
PostgreSQL server and mounts a tmpfs, which needs root) starts ``scanhd serve --workers 2`` on
SQLite and on a PostgreSQL server of its own (:mod:`tests.postgres`), with the photo directory
on a tmpfs, and puts a cell's traffic on it (:mod:`benchmarks.traffic`: recommends, feedback on
every tenth answer). Under that traffic it injects, one after the other:

- kill -9 of one worker (the supervisor replaces it);
- kill -9 of ``scanhd worker`` (``scanhd serve``'s worker child) while it runs a full retrain:
  serve starts another, which takes the lease over once the dead one's heartbeat stopped
  (``SCANHD_RETRAIN_TAKEOVER_SECONDS``, short here), marks the job ``abandoned`` and retries it;
- the photo disk full for 10 s (the tmpfs shrunk to what it holds, then grown back);
- PostgreSQL stopped for 10 s (PostgreSQL only);
- kill -9 of the supervisor: what is left of the service is killed and ``scanhd serve`` started
  again on the same port, as a process supervisor (systemd's control-group kill, a container's
  restart) does.

For each fault it prints the requests sent, those that failed (by status), the rows lost (every
2xx recommend and feedback checked by its id in the database afterwards, and the photo file of
every stored recommendation; must be 0) and the time to recover: from the end of the fault (the
kill, the database or the space back) to the first 2xx answer to a request sent after it.
The last table is a Markdown table, as the README quotes it.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from benchmarks.accounting import account_rows, lost_rows, read_stored
from benchmarks.cell_path import PAIRS, cell_pairs
from benchmarks.serving import (
    WORKERS,
    Server,
    get,
    link_shared_data,
    listening_pids,
    post_json,
    restart,
    running_server,
    wait_until_ready,
    worker_processes,
)
from benchmarks.traffic import Traffic, describe_failures, failures
from flywheel.store.database import sqlite_url
from flywheel.synth.world import default_world
from tests.postgres import PostgresServer, find_binaries
from tests.postgres import running_server as running_postgres

FEEDBACK_EVERY = 10
WARM_S = 5.0
"""Traffic before the fault."""
HOLD_S = 10.0
"""How long the database stays stopped and the disk full."""
AFTER_S = 5.0
"""Traffic after the first good answer."""
RECOVER_TIMEOUT_S = 180.0
PHOTO_DISK = "1G"
"""The photo tmpfs; the first start stores the default world's photos there."""
FULL_HEADROOM_BYTES = 2 * 1024**2
"""Room left on the shrunk photo disk: a few dozen photos, then it is full."""
RETRAIN_HEARTBEAT_S, RETRAIN_TAKEOVER_S = 1.0, 5.0
"""A killed worker's lease is taken over 5 s after its last heartbeat (60 s by default)."""
RETRY_TIMEOUT_S = 1200.0
"""A retried full retrain of the default world on a busy machine takes minutes."""


@dataclass
class Target:
    """One backend's running service and what the faults act on."""

    server: Server
    database_url: str
    postgres: PostgresServer | None
    photo_disk: Path | None
    """The photo directory's tmpfs mount point, if one could be mounted."""


@dataclass(frozen=True)
class Fault:
    name: str
    inject: Callable[[Target, Traffic], tuple[float, str]]
    """Does the fault under the traffic; returns when it ended (``time.monotonic()``) and a
    note on what the service did."""
    applies: Callable[[Target], str | None] = lambda target: None
    """Why the fault cannot run on this target, or None."""


@dataclass(frozen=True)
class Line:
    fault: str
    backend: str
    sent: int
    failed: Counter[int]
    lost: int | None
    recovered_s: float | None
    note: str


def kill_worker(target: Target, traffic: Traffic) -> tuple[float, str]:
    server = target.server
    started = server.workers_started()
    os.kill(server.worker_pids()[0], signal.SIGKILL)
    killed = time.monotonic()
    replaced = _wait_for(lambda: server.workers_started() > started)
    note = f"replacement ready {replaced - killed:.1f} s after the kill" if replaced else ""
    return killed, note or "no replacement within the timeout"


def kill_during_retrain(target: Target, traffic: Traffic) -> tuple[float, str]:
    server = target.server
    status, job = post_json(server, "/v1/models/retrain", server.admin_key, {"kind": "full"})
    if status != 202:
        return time.monotonic(), f"the retrain was not started ({status} {job})"

    def job_status(job_id: object) -> dict[str, object]:
        return _get_json(server, f"/v1/models/retrain/{job_id}")[1]

    if _wait_for(lambda: job_status(job["id"]).get("status") == "running") is None:
        return time.monotonic(), "scanhd worker did not start the retrain"
    [doomed] = worker_processes(server)
    os.kill(doomed, signal.SIGKILL)
    killed = time.monotonic()
    replaced = _wait_for(lambda: bool(set(worker_processes(server)) - {doomed}))

    def retried_by() -> object:
        report = job_status(job["id"]).get("report")
        return report.get("retried_by") if isinstance(report, dict) else None

    taken_over = _wait_for(lambda: retried_by() is not None)
    notes = [
        "scanhd worker " + (f"replaced after {replaced - killed:.1f} s" if replaced else "gone"),
        f"killed job {job_status(job['id']).get('status')}",
    ]
    if taken_over is not None:
        retry = retried_by()
        finished = _wait_for(
            lambda: job_status(retry).get("status") not in ("queued", "running"), RETRY_TIMEOUT_S
        )
        notes.append(
            f"retried after {taken_over - killed:.1f} s, the retry "
            + (
                f"{job_status(retry).get('status')} after {finished - killed:.0f} s"
                if finished
                else f"unfinished after {RETRY_TIMEOUT_S:.0f} s"
            )
        )
    return killed, "; ".join(notes)


def fill_photo_disk(target: Target, traffic: Traffic) -> tuple[float, str]:
    assert target.photo_disk is not None
    disk = os.statvfs(target.photo_disk)
    used = (disk.f_blocks - disk.f_bfree) * disk.f_frsize
    _remount(target.photo_disk, str(used + FULL_HEADROOM_BYTES))
    full = time.monotonic()
    _wait_for(lambda: any(a.status == 507 for a in list(traffic.answers)), timeout_s=60)
    readiness = get(target.server, "/readyz")[0]
    time.sleep(max(0.0, full + HOLD_S - time.monotonic()))
    _remount(target.photo_disk, PHOTO_DISK)
    return time.monotonic(), f"/readyz {readiness} while full"


def stop_postgres(target: Target, traffic: Traffic) -> tuple[float, str]:
    assert target.postgres is not None
    target.postgres.stop()
    stopped = time.monotonic()
    time.sleep(HOLD_S)
    target.postgres.start()
    back = time.monotonic()
    refused = [a.seconds for a in list(traffic.answers) if stopped <= a.sent_at < back and not a.ok]
    note = f"refusals answered in at most {1e3 * max(refused):.0f} ms" if refused else ""
    return back, note


def kill_supervisor(target: Target, traffic: Traffic) -> tuple[float, str]:
    server = target.server
    os.kill(server.process.pid, signal.SIGKILL)
    server.process.wait()
    time.sleep(1.0)  # a supervisor notices
    left = [pid for pid in listening_pids(server.port) if pid != server.process.pid]
    os.killpg(server.process.pid, signal.SIGKILL)  # what the killed supervisor left behind
    restarted = time.monotonic()
    restart(server)
    wait_until_ready(server)
    note = f"restarted 1 s after; {len(left)} orphaned workers served until then"
    return restarted, note


FAULTS = (
    Fault("kill -9 of one worker", kill_worker),
    Fault("kill -9 during a retrain", kill_during_retrain),
    Fault(
        "photo disk full for 10 s",
        fill_photo_disk,
        lambda target: None if target.photo_disk else "no tmpfs (needs root)",
    ),
    Fault(
        "PostgreSQL stopped for 10 s",
        stop_postgres,
        lambda target: None if target.postgres else "SQLite",
    ),
    Fault("kill -9 of the supervisor", kill_supervisor),
)


def run_fault(
    target: Target,
    fault: Fault,
    backend: str,
    pairs: Sequence[tuple[str, str]],
    numbers: Iterator[int],
    concurrency: int,
) -> Line | None:
    if fault.applies(target) is not None:
        return None
    server = target.server
    photo_dir = server.data_dir / "photos"
    _wait_for(lambda: len(server.worker_pids()) == WORKERS and get(server, "/readyz")[0] == 200)
    before = read_stored(target.database_url, photo_dir)
    traffic = Traffic(
        server.port,
        server.cell_key,
        pairs,
        concurrency=concurrency,
        feedback_every=FEEDBACK_EVERY,
        numbers=numbers,
    ).start()
    time.sleep(WARM_S)
    ended, note = fault.inject(target, traffic)
    _wait_for(lambda: traffic.first_good_after(ended) is not None)
    time.sleep(AFTER_S)
    answers = traffic.stop()
    first_good = traffic.first_good_after(ended)
    _wait_for(lambda: get(server, "/readyz")[0] == 200)
    stored = read_stored(target.database_url, photo_dir) - before
    lost = lost_rows(account_rows(answers, stored), stored)
    recovered = None if first_good is None else first_good - ended
    line = Line(fault.name, backend, len(answers), failures(answers), lost, recovered, note)
    print(json.dumps({**line.__dict__, "failed": dict(line.failed)}), flush=True)
    return line


@contextlib.contextmanager
def photo_tmpfs(data_dir: Path) -> Iterator[Path | None]:
    """A tmpfs mounted as the service's photo directory, or None when it cannot be mounted."""
    photos = data_dir / "photos"
    photos.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={PHOTO_DISK}", "tmpfs", str(photos)],
        capture_output=True,
        check=False,
    )
    if mounted.returncode != 0:
        yield None
        return
    try:
        yield photos
    finally:
        subprocess.run(["umount", "-l", str(photos)], check=False)


def _remount(mount_point: Path, size: str) -> None:
    subprocess.run(["mount", "-o", f"remount,size={size}", str(mount_point)], check=True)


@contextlib.contextmanager
def backend_database(backend: str, data_dir: Path) -> Iterator[tuple[str, PostgresServer | None]]:
    if backend == "sqlite":
        yield sqlite_url(data_dir / "scanhd.db"), None
        return
    binaries = find_binaries()
    if binaries is None:
        raise RuntimeError("PostgreSQL is not installed (apt-get install postgresql)")
    with running_postgres(binaries) as postgres:
        yield postgres.create_database(), postgres


def run_backend(backend: str, source: Path, concurrency: int, names: Sequence[str]) -> list[Line]:
    lines = []
    with contextlib.ExitStack() as stack:
        data_dir = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="scanhd-chaos-")))
        link_shared_data(source, data_dir)
        photo_disk = stack.enter_context(photo_tmpfs(data_dir))
        url, postgres = stack.enter_context(backend_database(backend, data_dir))
        settings = {
            "SCANHD_DATABASE_URL": url,
            "SCANHD_RETRAIN_AFTER_SAMPLES": "0",
            "SCANHD_RETRAIN_HEARTBEAT_SECONDS": str(RETRAIN_HEARTBEAT_S),
            "SCANHD_RETRAIN_TAKEOVER_SECONDS": str(RETRAIN_TAKEOVER_S),
            "SCANHD_PHOTO_STORE": "directory",  # the photo-disk fault fills the photo directory
        }
        server = stack.enter_context(running_server(data_dir, settings))
        target = Target(server, url, postgres, photo_disk)
        pairs = cell_pairs(default_world(source), PAIRS)
        numbers = itertools.count()
        for fault in FAULTS:
            if fault.name in names:
                line = run_fault(target, fault, backend, pairs, numbers, concurrency)
                if line is not None:
                    lines.append(line)
    return lines


def table(lines: Sequence[Line], concurrency: int) -> str:
    header = (
        f"| fault (under {concurrency} concurrent clients) | database | requests | failed "
        "(by status) | rows lost | recovered | what the service did |"
    )
    rows = [header, "|---|---|---:|---|---:|---:|---|"]
    for line in lines:
        failed = sum(line.failed.values())
        detail = f"{failed} ({describe_failures(line.failed)})" if failed else "0"
        recovered = (
            "not within timeout" if line.recovered_s is None else f"{line.recovered_s:.1f} s"
        )
        rows.append(
            f"| {line.fault} | {line.backend} | {line.sent} | {detail} | {line.lost} | "
            f"{recovered} | {line.note} |"
        )
    return "\n".join(rows)


def _wait_for(done: Callable[[], bool], timeout_s: float = RECOVER_TIMEOUT_S) -> float | None:
    """Poll ``done`` until it holds; returns when it did, or None after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if done():
            return time.monotonic()
        time.sleep(0.1)
    return None


def _get_json(server: Server, path: str) -> tuple[int, dict[str, object]]:
    connection = server.connection()
    try:
        connection.request("GET", path, headers={"X-API-Key": server.admin_key})
        response = connection.getresponse()
        return response.status, json.loads(response.read() or b"{}")
    finally:
        connection.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--data-dir", type=Path, default=Path("var"), help="the world and embeddings to reuse"
    )
    parser.add_argument(
        "--backends", nargs="+", default=["sqlite", "postgresql"], choices=["sqlite", "postgresql"]
    )
    parser.add_argument("--concurrency", type=int, default=4, help="concurrent clients")
    parser.add_argument(
        "--faults",
        nargs="+",
        default=[fault.name for fault in FAULTS],
        choices=[fault.name for fault in FAULTS],
        metavar="FAULT",
        help="which faults to inject (default: all)",
    )
    arguments = parser.parse_args()
    # Stopped by a signal, the run still stops its servers and unmounts its tmpfs.
    signal.signal(signal.SIGTERM, lambda number, frame: sys.exit(128 + number))
    lines = []
    for backend in arguments.backends:
        lines += run_backend(backend, arguments.data_dir, arguments.concurrency, arguments.faults)
    print()
    print(table(lines, arguments.concurrency))


if __name__ == "__main__":
    main()
