"""Followers: each in a thread of its own, and alive after a call that failed."""

from __future__ import annotations

import itertools
import logging
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import Engine
from sqlalchemy.exc import OperationalError

from app.following import Follower
from app.outage import OutageLog
from flywheel.store.database import make_engine

INTERVAL_S = 0.05
WITHIN_S = 5.0


@pytest.fixture
def engine(tmp_path: Path) -> Iterator[Engine]:
    made = make_engine(f"sqlite:///{tmp_path / 'scanhd.db'}")
    yield made
    made.dispose()


def test_a_follower_stuck_in_its_call_holds_up_no_other(engine: Engine) -> None:
    outage = OutageLog(60)
    release, stuck, other_called = threading.Event(), threading.Event(), threading.Event()

    def stuck_call() -> None:
        stuck.set()
        release.wait(WITHIN_S)

    slow = Follower("slow", stuck_call, INTERVAL_S, engine, outage)
    quick = Follower("quick", other_called.set, INTERVAL_S, engine, outage)
    slow.start()
    quick.start()
    try:
        assert stuck.wait(WITHIN_S)
        other_called.clear()
        assert other_called.wait(WITHIN_S), "the quick follower waited for the slow one"
    finally:
        release.set()
        slow.stop()
        quick.stop()


def test_a_follower_goes_on_after_a_failed_call_and_reports_a_database_error_as_an_outage(
    engine: Engine, caplog: pytest.LogCaptureFixture
) -> None:
    failures: list[BaseException] = [
        ValueError("a damaged reference"),
        OperationalError("SELECT 1", {}, Exception("connection refused")),
    ]
    called_after = threading.Event()

    def call() -> None:
        if failures:
            raise failures.pop(0)
        called_after.set()

    follower = Follower("reference follower", call, INTERVAL_S, engine, OutageLog(60))
    with caplog.at_level(logging.INFO):
        follower.start()
        try:
            assert called_after.wait(WITHIN_S), "the follower stopped after a failed call"
        finally:
            follower.stop()
    messages = [(record.name, record.getMessage()) for record in caplog.records]
    assert ("scanhd.following", "reference follower failed") in messages
    assert any(name == "scanhd.database" and "unavailable" in text for name, text in messages)
    assert ("scanhd.database", "database available again") in messages


def test_a_stopped_follower_calls_no_more(engine: Engine) -> None:
    calls: list[float] = []
    follower = Follower(
        "counted", lambda: calls.append(time.monotonic()), INTERVAL_S, engine, OutageLog(60)
    )
    follower.start()
    deadline = time.monotonic() + WITHIN_S
    while not calls and time.monotonic() < deadline:
        time.sleep(INTERVAL_S)
    follower.stop()
    stopped_at = len(calls)
    time.sleep(5 * INTERVAL_S)
    assert calls and len(calls) == stopped_at


def test_with_a_backoff_each_failed_call_doubles_the_wait_up_to_its_bound(engine: Engine) -> None:
    calls: list[float] = []
    six = threading.Event()

    def failing() -> None:
        calls.append(time.monotonic())
        if len(calls) == 6:
            six.set()
        raise OperationalError("SELECT 1", {}, Exception("connection refused"))

    follower = Follower("failing", failing, 0.01, engine, OutageLog(60), backoff_max_s=0.08)
    follower.start()
    try:
        assert six.wait(WITHIN_S)
    finally:
        follower.stop()
    gaps = [later - earlier for earlier, later in itertools.pairwise(calls[:6])]
    # After failures 1 to 5: the interval, twice it, four times, then the bound (a wait is never
    # much shorter than asked).
    wanted = [0.01, 0.02, 0.04, 0.08, 0.08]
    assert all(gap >= bound - 0.005 for gap, bound in zip(gaps, wanted, strict=True)), gaps
