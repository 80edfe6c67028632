"""Beyond ``max_inflight`` requests a worker answers 503 at once; health and metrics never."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import pytest

from flywheel.store.models import RecommendationRecord
from tests.app.service.conftest import Artifact, Service, running_on_sqlite
from tests.app.service.errors import assert_error

LIMIT = 2
WAIT_S = 30


@pytest.fixture
def limited(tmp_path: Path, model: Artifact) -> Iterator[Service]:
    with running_on_sqlite(tmp_path, model, max_inflight=LIMIT) as started:
        yield started


class Blocker:
    """A route on the real app that holds its request until released."""

    def __init__(self, service: Service) -> None:
        self.inside = threading.Semaphore(0)
        self.release = threading.Event()
        service.client.app.add_api_route("/blocking", self._hold, methods=["GET"])  # type: ignore[attr-defined]

    def _hold(self) -> dict[str, str]:
        self.inside.release()
        self.release.wait(WAIT_S)
        return {"status": "released"}

    def fill(self, service: Service, pool: ThreadPoolExecutor, count: int) -> list[Future[int]]:
        """``count`` requests, returned once every one of them is inside the route."""
        held = [
            pool.submit(lambda: service.client.get("/blocking").status_code) for _ in range(count)
        ]
        for _ in held:
            assert self.inside.acquire(timeout=WAIT_S)
        return held


def test_requests_beyond_the_limit_get_503_at_once_and_the_limit_frees_again(
    limited: Service, photo: bytes
) -> None:
    blocker = Blocker(limited)
    with ThreadPoolExecutor(LIMIT) as pool:
        held = blocker.fill(limited, pool, LIMIT)
        # Answered while the others are still held: refused, not queued behind them.
        shed = limited.recommend(photo)
        error = assert_error(shed, 503, "overloaded")
        assert str(LIMIT) in error["message"]
        assert shed.headers["Retry-After"] == "1"
        assert shed.headers["Connection"] == "close"  # the retry may go to another worker
        assert limited.client.get("/blocking").status_code == 503
        for exempt in ("/healthz", "/readyz", "/metrics"):
            assert limited.client.get(exempt).status_code == 200, exempt
        assert not any(future.done() for future in held)
        blocker.release.set()
        assert [future.result(timeout=WAIT_S) for future in held] == [200] * LIMIT
    assert limited.count(RecommendationRecord) == 0  # the shed recommend stored nothing
    assert limited.recommend(photo).status_code == 200
    blocker.release.clear()
    with ThreadPoolExecutor(LIMIT) as pool:  # the whole limit is free again, not one slot
        held = blocker.fill(limited, pool, LIMIT)
        blocker.release.set()
        assert [future.result(timeout=WAIT_S) for future in held] == [200] * LIMIT
