"""A worker computes at most ``answer_threads`` recommendations at once; the others wait their
turn and are answered, not refused."""

from __future__ import annotations

import threading
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest

from flywheel.store.models import RecommendationRecord
from tests.app.service.conftest import Artifact, Service, running_on_sqlite

SLOTS = 2
REQUESTS = 5
WAIT_S = 30


@pytest.fixture
def slotted(tmp_path: Path, model: Artifact) -> Iterator[Service]:
    # Room for every request, so none is shed and only the answer slots hold them back.
    with running_on_sqlite(tmp_path, model, answer_threads=SLOTS, max_inflight=REQUESTS) as started:
        yield started


class HeldEncoder:
    """The service's own photo encoder, each call held at its start until released."""

    def __init__(self, service: Service) -> None:
        self.encoder = service.state.encoder
        self.encode = self.encoder.encode_images
        self.lock = threading.Lock()
        self.inside = 0
        self.most_inside = 0
        self.entered = threading.Semaphore(0)
        self.release = threading.Event()
        self.encoder.encode_images = self._held  # type: ignore[method-assign]

    def _held(self, images: Sequence[Any]) -> Any:
        with self.lock:
            self.inside += 1
            self.most_inside = max(self.most_inside, self.inside)
        self.entered.release()
        try:
            self.release.wait(WAIT_S)
            return self.encode(images)
        finally:
            with self.lock:
                self.inside -= 1

    def restore(self) -> None:
        self.encoder.encode_images = self.encode  # type: ignore[method-assign]


def test_answers_beyond_the_slots_wait_their_turn_and_are_all_answered(
    slotted: Service, photo: bytes
) -> None:
    held = HeldEncoder(slotted)
    try:
        with ThreadPoolExecutor(REQUESTS) as pool:
            futures = [pool.submit(slotted.recommend, photo) for _ in range(REQUESTS)]
            for _ in range(SLOTS):
                assert held.entered.acquire(timeout=WAIT_S)
            # The rest have arrived and wait for a slot instead of computing beside the two.
            assert not held.entered.acquire(timeout=1.0)
            assert held.inside == SLOTS
            held.release.set()
            statuses = [future.result(timeout=WAIT_S).status_code for future in futures]
    finally:
        held.release.set()
        held.restore()
    assert statuses == [200] * REQUESTS
    assert held.most_inside == SLOTS
    assert slotted.count(RecommendationRecord) == REQUESTS
