"""The encoders' lock: waiters in order, background work after everyone else."""

from __future__ import annotations

import threading
import time

from scanhd.encoders.threads import FairLock, background


def wait_until_queued(lock: FairLock, waiters: int) -> None:
    """Return once ``waiters`` threads hold a ticket inside ``__enter__``, so that the order in
    which they asked is fixed before the holder lets go."""
    deadline = time.monotonic() + 5
    while sum(len(queue) for queue in lock._waiting.values()) < waiters:
        assert time.monotonic() < deadline, "the waiter never asked for the lock"
        time.sleep(0.001)


def test_a_waiting_thread_goes_before_the_holder_asks_again() -> None:
    lock = FairLock()
    order: list[str] = []

    def waiter() -> None:
        with lock:
            order.append("waiter")

    with lock:
        thread = threading.Thread(target=waiter)
        thread.start()
        wait_until_queued(lock, 1)
    # Released; taken again at once, as an encoder's batch loop does.
    with lock:
        order.append("holder")
    thread.join(5)
    assert order == ["waiter", "holder"]


def test_every_thread_gets_its_turn_and_none_overlap() -> None:
    lock = FairLock()
    inside = 0
    overlaps = 0
    turns: list[int] = []

    def work(name: int) -> None:
        nonlocal inside, overlaps
        for _ in range(50):
            with lock:
                inside += 1
                overlaps += inside > 1
                turns.append(name)
                inside -= 1

    threads = [threading.Thread(target=work, args=(name,)) for name in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(10)
    assert overlaps == 0
    assert sorted(turns) == sorted(list(range(4)) * 50)


def test_background_work_waits_for_every_other_waiter() -> None:
    lock = FairLock()
    order: list[str] = []

    def refit() -> None:
        with background(), lock:
            order.append("refit")

    def retrain() -> None:
        with lock:
            order.append("retrain")

    with lock:
        threads = []
        for queued, target in enumerate((refit, retrain), start=1):
            threads.append(threading.Thread(target=target))
            threads[-1].start()
            wait_until_queued(lock, queued)  # the refit asks first and waits
    for thread in threads:
        thread.join(5)
    assert order == ["retrain", "refit"]
