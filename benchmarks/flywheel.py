"""The flywheel's figures: checking the default world, incremental updates beside a full
retrain, and how soon a reviewer's correction answers in ``/v1/recommend``.

``python -m benchmarks.flywheel`` runs the in-process figures; the correction figure runs inside
the service benchmark, against its real server (:func:`bench_correction`).
"""

from __future__ import annotations

import argparse
import base64
import http.client
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from benchmarks.figures import at_most, row, section
from flywheel.checks import check_dataset
from flywheel.synth.world import default_world
from scanhd.dataset import read_dataset
from scanhd.encoders import LiteEncoder
from scanhd.encoders.cache import EmbeddingCache
from scanhd.profile import load_profile
from scanhd.splits import key_split
from scanhd.training import TrainingConfig, annotate_dataset, embed_dataset

VISIBLE_TIMEOUT_S = 30.0


def bench_check(data_dir: Path) -> None:
    section("flywheel: consistency checks over the default world")
    cache = EmbeddingCache(data_dir / "embeddings", LiteEncoder())
    result = check_dataset(default_world(data_dir), load_profile(), cache)
    failed = sum(not report.passed for report in result.reports)
    row("scanhd check, 5,184 samples", result.seconds, "s", at_most(120))
    row("samples failing a check (clean world)", 100 * failed / len(result.reports), "%")


def bench_updates(data_dir: Path) -> None:
    """``partial_fit`` of one key's views beside a full fit on the rest, same embeddings.

    BLAS runs one thread, as in a service worker (which is where retraining runs).
    """
    with threadpool_limits(limits=1, user_api="blas"):
        _bench_updates(data_dir)


def _bench_updates(data_dir: Path) -> None:
    profile = load_profile()
    dataset = read_dataset(default_world(data_dir), profile)
    encoder = LiteEncoder()
    cache = EmbeddingCache(data_dir / "embeddings", encoder)
    images, texts = embed_dataset(dataset, cache, progress=False)
    config = TrainingConfig()
    annotations = annotate_dataset(dataset, encoder, cache, config)
    keys = dataset.column("key")
    base, new = key_split(keys, 1 / len(set(keys)), seed=0)  # one key's 27 views are new
    started = time.perf_counter()
    model = config.recommender(profile)
    model.fit(images[base], texts[base], dataset.targets[base], annotations.select(base))
    full_s = time.perf_counter() - started
    single = []
    for index in new:
        started = time.perf_counter()
        model.partial_fit(images[[index]], texts[[index]], dataset.targets[[index]])
        single.append(time.perf_counter() - started)
    started = time.perf_counter()
    model.partial_fit(images[new], texts[new], dataset.targets[new])
    batch_s = time.perf_counter() - started
    started = time.perf_counter()
    model.unlearn(images[new], texts[new], dataset.targets[new], model.update_weights_)
    unlearn_s = time.perf_counter() - started
    section("flywheel: incremental update beside a full retrain (D = 10,000)")
    row("full retrain on 5,157 samples", full_s, "s")
    row("partial_fit, one sample", 1e3 * float(np.median(single)), "ms", at_most(5))
    row(
        f"partial_fit, one key ({len(new)} views), per sample",
        1e3 * batch_s / len(new),
        "ms",
        at_most(5),
    )
    row("unlearn, one key, per sample", 1e3 * unlearn_s / len(new), "ms")
    row("full retrain / incremental update of one key", full_s / batch_s, "x")


def bench_correction(server: Any, cell_key: str, reviewer: str, admin: str) -> None:
    """Revise one queued sample as the refiner suggests and time until ``/v1/recommend``
    answers from a model that learned the revision.

    ``server`` is the service benchmark's running server (its ``connection()``); the first
    start put the default world's flagged samples in the queue. The first start's model is
    activated again first (a rollback): a version trained outside the flywheel, as the
    activation figure's is, is retrained in full rather than incrementally.
    """
    _, models = _call(server, "GET", "/v1/models", admin)
    first = min(models["data"], key=lambda version: version["created_at"])["version"]
    status, _ = _call(server, "POST", f"/v1/models/{first}/activate", admin)
    assert status == 200, status
    time.sleep(1.0)  # every worker follows within the poll interval
    status, page = _call(server, "GET", "/v1/review/queue?limit=50", reviewer)
    # A training sample: a held-out one is never learned, so its revision retrains nothing.
    items = [
        item
        for item in page.get("data", [])
        if item["sample"] is not None and item["sample"]["split"] == "train"
    ]
    section("flywheel: one reviewed correction, as the cells see it")
    if status != 200 or not items:
        print("  (no queued training sample to correct; figure skipped)")
        return
    item = items[0]
    sample = item["sample"]
    photo = _photo(server, sample["id"], reviewer)
    before = _answer_version(server, cell_key, photo, sample["instruction"])
    _call(server, "POST", f"/v1/review/{item['id']}/claim", reviewer)
    revised = time.perf_counter()
    revision = {"decision": "revise", "parameters": _corrected(item)}
    status, _ = _call(server, "POST", f"/v1/review/{item['id']}/verdict", reviewer, revision)
    assert status == 200, status
    first = every = None
    streak = 0
    while time.perf_counter() - revised < VISIBLE_TIMEOUT_S:
        if _answer_version(server, cell_key, photo, sample["instruction"]) != before:
            first = first or time.perf_counter() - revised
            streak += 1
            if streak == 10:  # ten answers in a row, so both workers have it
                every = time.perf_counter() - revised
                break
        else:
            streak = 0
    if first is None or every is None:
        print(f"  (no answer by a retrained model within {VISIBLE_TIMEOUT_S:.0f} s)")
        return
    row("verdict -> first answer by the retrained model", first, "s", at_most(2))
    row("verdict -> every answer by it (10 in a row)", every, "s", at_most(2))


def _corrected(item: dict[str, Any]) -> dict[str, Any]:
    """The refiner's suggested parameters, or the light intensity a reviewer would change."""
    suggested = (item["suggestion"] or {}).get("parameters")
    if suggested:
        return dict(suggested)
    parameters = dict(item["sample"]["parameters"])
    parameters["light_intensity"] = "low" if parameters["light_intensity"] != "low" else "normal"
    return parameters


def _call(
    server: Any, method: str, path: str, key: str, body: dict[str, Any] | None = None
) -> tuple[int, dict[str, Any]]:
    connection: http.client.HTTPConnection = server.connection()
    try:
        headers = {"X-API-Key": key, "Content-Type": "application/json"}
        connection.request(method, path, body=json.dumps(body or {}), headers=headers)
        response = connection.getresponse()
        return response.status, json.loads(response.read() or b"{}")
    finally:
        connection.close()


def _photo(server: Any, sample_id: str, key: str) -> bytes:
    connection: http.client.HTTPConnection = server.connection()
    try:
        connection.request("GET", f"/v1/samples/{sample_id}/photo", headers={"X-API-Key": key})
        return connection.getresponse().read()
    finally:
        connection.close()


def _answer_version(server: Any, key: str, photo: bytes, instruction: str) -> str:
    status, answer = _call(
        server,
        "POST",
        "/v1/recommend",
        key,
        {"image_base64": base64.b64encode(photo).decode(), "instruction": instruction},
    )
    assert status == 200, answer
    return str(answer["model_version"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--data-dir", type=Path, default=Path("var"))
    arguments = parser.parse_args()
    bench_check(arguments.data_dir)
    bench_updates(arguments.data_dir)


if __name__ == "__main__":
    main()
