"""Notifications: a committed change wakes a waiting listener on PostgreSQL at once; a rolled
back one wakes nobody; a dropped listening connection falls back to the poll and listens again;
on SQLite a listener is the poll alone."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import Engine, text

from flywheel.store.database import make_engine, session_factory, sqlite_url, transaction
from flywheel.store.notifications import MODEL_CHANNEL, RETRAIN_CHANNEL, Listener, notify
from tests.postgres import PostgresServer

POLL_S = 60.0
"""Longer than any of these tests may take: a wait that returns early was woken."""
WOKEN_WITHIN_S = 20.0
"""A generous bound on a loaded machine, far below the poll."""


@pytest.fixture
def engine(postgres: PostgresServer) -> Iterator[Engine]:
    engine = make_engine(postgres.create_database())
    try:
        yield engine
    finally:
        engine.dispose()


def notify_committed(engine: Engine, channel: str) -> None:
    with transaction(session_factory(engine)) as session:
        notify(session, channel)


def wait_in_thread(listener: Listener, timeout_s: float) -> tuple[threading.Thread, list[bool]]:
    woken: list[bool] = []
    thread = threading.Thread(target=lambda: woken.append(listener.wait(timeout_s)))
    thread.start()
    return thread, woken


def test_a_committed_notification_wakes_a_waiting_listener_at_once(engine: Engine) -> None:
    listener = Listener(engine, MODEL_CHANNEL, stop=threading.Event()).listen()
    try:
        started = time.monotonic()
        thread, woken = wait_in_thread(listener, POLL_S)
        time.sleep(0.2)
        notify_committed(engine, MODEL_CHANNEL)
        thread.join(WOKEN_WITHIN_S)
        assert woken == [True]
        assert time.monotonic() - started < WOKEN_WITHIN_S
    finally:
        listener.close()


def test_only_its_own_channels_and_only_committed_changes_wake_a_listener(engine: Engine) -> None:
    listener = Listener(engine, MODEL_CHANNEL, stop=threading.Event()).listen()
    try:
        notify_committed(engine, RETRAIN_CHANNEL)
        with session_factory(engine)() as session:
            notify(session, MODEL_CHANNEL)
            session.rollback()
        assert listener.wait(1.0) is False
    finally:
        listener.close()


def test_notifications_that_came_together_wake_a_listener_once(engine: Engine) -> None:
    listener = Listener(engine, RETRAIN_CHANNEL, stop=threading.Event()).listen()
    try:
        for _ in range(3):
            notify_committed(engine, RETRAIN_CHANNEL)
        time.sleep(0.5)
        assert listener.wait(POLL_S) is True
        assert listener.wait(0.5) is False
    finally:
        listener.close()


def test_a_dropped_listening_connection_falls_back_to_the_poll_and_listens_again(
    engine: Engine,
) -> None:
    listener = Listener(engine, MODEL_CHANNEL, stop=threading.Event()).listen()
    try:
        with engine.connect() as connection:
            dropped = connection.execute(
                text(
                    "SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE query = :listen"
                ),
                {"listen": f"LISTEN {MODEL_CHANNEL}"},
            ).all()
        assert dropped == [(True,)]
        assert listener.wait(1.0) is False  # no error: it waited out the poll instead
        listener.listen()
        thread, woken = wait_in_thread(listener, POLL_S)
        notify_committed(engine, MODEL_CHANNEL)
        thread.join(WOKEN_WITHIN_S)
        assert woken == [True]
    finally:
        listener.close()


def test_a_stop_ends_a_wait(engine: Engine) -> None:
    stop = threading.Event()
    listener = Listener(engine, MODEL_CHANNEL, stop=stop).listen()
    try:
        started = time.monotonic()
        thread, woken = wait_in_thread(listener, POLL_S)
        stop.set()
        thread.join(WOKEN_WITHIN_S)
        assert woken == [False]
        assert time.monotonic() - started < WOKEN_WITHIN_S
    finally:
        listener.close()


def test_on_sqlite_a_listener_is_the_poll_alone(tmp_path: Path) -> None:
    engine = make_engine(sqlite_url(tmp_path / "scanhd.db"))
    try:
        listener = Listener(engine, MODEL_CHANNEL, stop=threading.Event()).listen()
        notify_committed(engine, MODEL_CHANNEL)  # nothing to send on SQLite, and no error
        started = time.monotonic()
        assert listener.wait(0.3) is False
        assert time.monotonic() - started >= 0.3
    finally:
        engine.dispose()
