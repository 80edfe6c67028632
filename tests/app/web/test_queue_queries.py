"""The review queue page reads a fixed number of statements whatever its length, on a real
database (SQLite file and PostgreSQL)."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from sqlalchemy import event

from flywheel.review import queue
from flywheel.store import versions
from flywheel.store.database import transaction
from tests.app.service.conftest import Service
from tests.app.web.test_pages import sign_in
from tests.flywheel.review.test_queue import add_sample
from tests.flywheel.store.conftest import add_recommendation, manifest

BACKGROUND_THREADS = ("model-follower",)
"""Threads of the service that poll the database on their own, not for the request."""


def add_items(service: Service, seeds: range) -> None:
    """One queued key per seed: every third about a live recommendation, the rest about a stored
    sample; every fifth claimed, so that both of the page's tables grow."""
    with transaction(service.state.sessions) as session:
        if not any(row.version == "v1" for row in versions.list_versions(session)):
            versions.add_version(session, b"artifact", manifest("v1"))  # the records' model
        for seed in seeds:
            if seed % 3 == 0:
                subject: dict[str, Any] = {
                    "recommendation_id": add_recommendation(
                        session, service.state.photos, seed=100 + seed
                    ).id
                }
            else:
                subject = {"sample_id": add_sample(session, service.state.photos, seed).id}
            item = queue.enqueue(session, source="check", reasons=[], uncertainty=0.1, **subject)
            if seed % 5 == 0:
                queue.claim(session, item.id, "ana")


@contextmanager
def request_statements(service: Service) -> Iterator[list[str]]:
    """The SQL statements run for requests inside the block (not the background polls)."""
    statements: list[str] = []

    def record(_connection: Any, _cursor: Any, statement: str, *_: Any) -> None:
        if threading.current_thread().name not in BACKGROUND_THREADS:
            statements.append(statement)

    engine = service.state.engine
    event.listen(engine, "before_cursor_execute", record)
    try:
        yield statements
    finally:
        event.remove(engine, "before_cursor_execute", record)


def queue_page_statements(service: Service, rows: int) -> int:
    with request_statements(service) as statements:
        page = service.client.get("/review")
    assert page.status_code == 200, page.text
    assert page.text.count("data-group-key=") == rows
    return len(statements)


def test_the_queue_page_runs_as_many_statements_for_30_keys_as_for_3(service: Service) -> None:
    assert sign_in(service).status_code == 303
    add_items(service, range(3))
    queue_page_statements(service, 3)  # the first page may set up what later ones reuse
    three = queue_page_statements(service, 3)
    add_items(service, range(3, 30))
    thirty = queue_page_statements(service, 30)
    assert thirty == three
    assert three <= 8
