"""Leases: a heartbeat keeps one alive past its time to live; once it stops, it is taken over."""

from __future__ import annotations

import time
from datetime import timedelta

from sqlalchemy.orm import Session, sessionmaker

from flywheel.store import leases

TTL = timedelta(seconds=0.6)
BEAT = timedelta(seconds=0.1)


def test_a_beating_lease_outlives_its_ttl_and_a_stopped_one_is_taken_over(
    sessions: sessionmaker[Session],
) -> None:
    assert leases.acquire(sessions, "job", "first", TTL)
    heartbeat = leases.Heartbeat(sessions, "job", "first", TTL, BEAT).start()
    try:
        time.sleep(3 * TTL.total_seconds())
        assert not leases.acquire(sessions, "job", "second", TTL)
        assert leases.held(sessions, "job") == "first"
    finally:
        heartbeat.stop()
    time.sleep(TTL.total_seconds() + BEAT.total_seconds())
    assert leases.held(sessions, "job") is None
    assert leases.acquire(sessions, "job", "second", TTL)
    assert leases.held(sessions, "job") == "second"


def test_a_heartbeat_whose_lease_was_taken_over_stops_and_says_so(
    sessions: sessionmaker[Session],
) -> None:
    assert leases.acquire(sessions, "job", "first", TTL)
    leases.release(sessions, "job", "first")
    assert leases.acquire(sessions, "job", "second", TTL)
    heartbeat = leases.Heartbeat(sessions, "job", "first", TTL, BEAT).start()
    try:
        deadline = time.monotonic() + 5
        while not heartbeat.lost and time.monotonic() < deadline:
            time.sleep(0.05)
        assert heartbeat.lost
        assert leases.held(sessions, "job") == "second"
    finally:
        heartbeat.stop()
    assert not leases.renew(sessions, "job", "first", TTL)
    assert leases.renew(sessions, "job", "second", TTL)
