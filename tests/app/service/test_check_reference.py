"""The consistency reference: ``scanhd worker`` fits and stores it, the web workers load it and
never fit one themselves."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from sqlalchemy import func, select

from flywheel.review.store_checks import NO_REFERENCE, StoreChecker
from flywheel.store import check_references, samples
from flywheel.store.database import transaction
from flywheel.store.models import CheckReference, Sample
from tests.app.service.conftest import Service

VIEWS_PER_KEY = 3
NO_FIT_WAIT_S = 15
"""Longer than a fit of these few samples on first need, as a web worker once made, takes."""


def world_samples(service: Service, world: Path, keys: int) -> list[str]:
    """``VIEWS_PER_KEY`` views of each of the first ``keys`` keys of the world, canonical; the
    ids of the samples."""
    by_key: dict[str, list[dict[str, Any]]] = {}
    for line in (world / "manifest.jsonl").read_text(encoding="utf-8").splitlines():
        record = json.loads(line)
        views = by_key.setdefault(record["key"], [])
        if len(views) < VIEWS_PER_KEY:
            views.append(record)
        if len(by_key) > keys:
            break
    ids = []
    with transaction(service.state.sessions) as session:
        for views in list(by_key.values())[:keys]:
            for record in views:
                sha256 = service.state.photos.put(session, (world / record["image"]).read_bytes())
                row = samples.add_sample(
                    session,
                    samples.SampleInput(
                        instruction=record["instruction"],
                        photo_sha256=sha256,
                        parameters=record["parameters"],
                        slots=record["slots"],
                        provenance="world",
                        key=record["key"],
                        object_id=record["object"],
                    ),
                    actor="test",
                    reason="test",
                )
                samples.set_status(session, row, "canonical", actor="test", reason="test")
                ids.append(row.id)
    return ids


def skipped_for_no_reference(results: list[dict[str, Any]]) -> set[str]:
    return {result["name"] for result in results if NO_REFERENCE in json.dumps(result)}


def check(service: Service, checker: StoreChecker, sample_id: str) -> list[dict[str, Any]]:
    with service.session() as session:
        return checker.check_sample(session, session.get_one(Sample, sample_id))


def test_a_web_worker_never_fits_and_checks_against_the_stored_reference(
    service: Service, small_world: Path
) -> None:
    reference_ids = world_samples(service, small_world, keys=3)
    web = service.state.checker
    without = check(service, web, reference_ids[0])
    assert skipped_for_no_reference(without) >= {"appearance", "label_error"}, without
    deadline = time.monotonic() + NO_FIT_WAIT_S
    while time.monotonic() < deadline:  # a fit on first need would finish meanwhile
        assert not web.fitted
        time.sleep(0.2)
    assert service.count(CheckReference) == 0

    worker = StoreChecker(
        service.state.sessions, service.state.encoder, service.state.profile, service.state.photos
    )
    assert worker.update_reference()
    assert not worker.update_reference()  # nothing changed since: no second fit
    deadline = time.monotonic() + 5
    while web.reference_id is None:  # the model follower's poll loads it
        assert time.monotonic() < deadline, "the web worker did not load the stored reference"
        time.sleep(0.1)
    assert web.reference_id == worker.reference_id
    assert skipped_for_no_reference(check(service, web, reference_ids[0])) == set()

    # A changed canonical set gets a new reference; only the newest few are kept.
    for _ in range(check_references.KEEP + 1):
        world_samples(service, small_world, keys=4 + _)
        assert worker.update_reference()
    with service.session() as session:
        stored = session.scalar(select(func.count()).select_from(CheckReference))
        newest = check_references.newest(session)
    assert stored == check_references.KEEP
    assert newest is not None and newest.id == worker.reference_id
    assert newest.samples == service.count(Sample)
