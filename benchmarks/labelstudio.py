"""``scanhd labelstudio import`` timed as a reviewer runs it: a bad file refused, and 300
annotations applied (accepts, rejects and revisions), each in a fresh process. The command's
own time is timed apart from loading its modules (the same for every ``scanhd`` command).

The store holds 300 queued samples and 300 canonical ones whose consistency reference is
already stored, as ``scanhd worker`` keeps it; the revisions are checked against it.
``python -m benchmarks.labelstudio`` (SQLite; ``--database-url`` for PostgreSQL).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from benchmarks.figures import at_most, row, section
from flywheel.review.routing import route_checked
from flywheel.review.store_checks import StoreChecker
from flywheel.store import samples
from flywheel.store.database import make_engine, session_factory, sqlite_url, transaction, upgrade
from flywheel.store.photo_directory import DirectoryPhotoStore
from flywheel.store.vocabulary import Provenance, SampleStatus
from scanhd.encoders import build_encoder
from scanhd.profile import load_profile
from tests.photos import encoded

ANNOTATIONS = 300
REVISIONS = 50
REJECTS = 50
LEVELS = {
    "sampling_frequency": 500,
    "measurement_range_x": "half",
    "exposure_time": 60,
    "cmos_dynamic_range": 5,
    "light_intensity": "normal",
}
FAILING = {"name": "instruction", "passed": False, "reason": "slots differ", "score": 0.5}


def fill_store(url: str, data_dir: Path) -> None:
    """300 canonical samples with their reference stored, and 300 queued samples."""
    engine = make_engine(url)
    sessions = session_factory(engine)
    photos = DirectoryPhotoStore(data_dir / "photos")
    try:
        with transaction(sessions) as session:
            for index in range(2 * ANNOTATIONS):
                queued = index >= ANNOTATIONS
                sample = samples.add_sample(
                    session,
                    samples.SampleInput(
                        instruction="check the solder joints up close",
                        photo_sha256=photos.put(session, encoded("PNG", seed=index)),
                        parameters=dict(LEVELS),
                        provenance=Provenance.IMPORT,
                        key=f"k{index:04d}",
                    ),
                    actor="benchmark",
                    reason="benchmark sample",
                )
                if queued:
                    route_checked(session, sample, [FAILING], actor="benchmark")
                else:
                    samples.set_status(
                        session,
                        sample,
                        SampleStatus.CANONICAL,
                        actor="benchmark",
                        reason="benchmark",
                    )
        StoreChecker(sessions, build_encoder("lite"), load_profile(), photos).update_reference()
    finally:
        engine.dispose()


COMMAND = """
import json, sys, time
started = time.perf_counter()
from app.cli.main import main
loaded, cpu = time.perf_counter(), time.process_time()
status = main(sys.argv[1:])
ran, cpu = time.perf_counter() - loaded, time.process_time() - cpu
print(json.dumps([loaded - started, ran, cpu, status]))
"""


def scanhd(environment: dict[str, str], *arguments: str) -> tuple[float, float, float, int, str]:
    """One ``scanhd`` command in a process of its own: the seconds its modules take to load,
    the seconds the command itself takes and the CPU seconds it spends (what it takes on a
    free core), its exit status and its output."""
    done = subprocess.run(
        [sys.executable, "-c", COMMAND, *arguments],
        env=environment,
        capture_output=True,
        text=True,
        check=False,
    )
    *output, timings = done.stdout.splitlines() or [""]
    loading, running, cpu, status = json.loads(timings)
    return loading, running, cpu, status, "\n".join(output) + done.stderr


def annotated(task: dict[str, Any], result: list[dict[str, Any]]) -> dict[str, Any]:
    annotation = {"id": 1, "completed_by": 1, "created_username": " ann@plant.example, 1"}
    return {**task, "annotations": [{**annotation, "result": result}]}


def annotate(tasks: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Accept most, reject some, revise the exposure of others."""
    done = []
    for index, task in enumerate(tasks):
        kept = list(task["predictions"][0]["result"])
        if index < REVISIONS:
            value = {"choices": ["120"]}
            kept = [{**r, "value": value} if r["from_name"] == "exposure_time" else r for r in kept]
        elif index < REVISIONS + REJECTS:
            decision = {"choices": ["reject"]}
            kept.append({**kept[0], "id": "decision", "from_name": "decision", "value": decision})
        done.append(annotated(task, kept))
    return done


def bench_import(database_url: str | None) -> None:
    section("Label Studio: scanhd labelstudio import, each a fresh command")
    with tempfile.TemporaryDirectory() as temporary:
        root = Path(temporary)
        url = database_url or sqlite_url(root / "scanhd.db")
        upgrade(url)
        fill_store(url, root)
        environment = {
            **os.environ,
            "SCANHD_DATABASE_URL": url,
            "SCANHD_DATA_DIR": str(root),
            "SCANHD_PHOTO_STORE": "directory",
        }
        tasks_path = root / "tasks.json"
        loading, seconds, _, status, output = scanhd(
            environment, "labelstudio", "export", "--out", str(tasks_path), "--limit", "1000"
        )
        assert status == 0, output
        row("load the scanhd command's modules", loading, "s", note="before any command runs")
        tasks = json.loads(tasks_path.read_text())
        assert len(tasks) == ANNOTATIONS, output
        row(f"export {ANNOTATIONS} tasks", seconds, "s")

        done = annotate(tasks)
        bad = root / "bad.json"
        broken = {**done[-1]["annotations"][0], "result": [{"from_name": "gain"}]}
        bad.write_text(json.dumps([*done[:-1], {**done[-1], "annotations": [broken]}]))
        _, seconds, cpu, status, output = scanhd(environment, "labelstudio", "import", str(bad))
        assert status == 1 and f"task #{ANNOTATIONS}" in output, output
        row("refuse a file whose last task is bad", seconds, "s", at_most(2))
        row("  its CPU time", cpu, "s", at_most(2))

        good = root / "annotations.json"
        good.write_text(json.dumps(done))
        _, seconds, cpu, status, output = scanhd(environment, "labelstudio", "import", str(good))
        assert status == 0 and f"imported {ANNOTATIONS} verdicts" in output, output
        note = f"{REVISIONS} revise, {REJECTS} reject, the rest accept"
        row(f"apply {ANNOTATIONS} annotations", seconds, "s", at_most(10), note)
        row("  its CPU time", cpu, "s", at_most(10))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--database-url", help="an empty database (default: a SQLite file)")
    bench_import(parser.parse_args().database_url)


if __name__ == "__main__":
    main()
