"""The encoders' lock: waiters in order, background work after everyone else."""

from __future__ import annotations

import threading
import time

from scanhd.encoders.threads import FairLock, background


def test_a_waiting_thread_goes_before_the_holder_asks_again() -> None:
    lock = FairLock()
    order: list[str] = []
    asked = threading.Event()

    def waiter() -> None:
        asked.set()
        with lock:
            order.append("waiter")

    with lock:
        thread = threading.Thread(target=waiter)
        thread.start()
        asked.wait(5)
        time.sleep(0.05)  # the waiter is inside __enter__, holding a ticket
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
    asked = {name: threading.Event() for name in ("refit", "retrain")}

    def refit() -> None:
        with background():
            asked["refit"].set()
            with lock:
                order.append("refit")

    def retrain() -> None:
        asked["retrain"].set()
        with lock:
            order.append("retrain")

    with lock:
        threads = []
        for name, target in (("refit", refit), ("retrain", retrain)):
            threads.append(threading.Thread(target=target))
            threads[-1].start()
            asked[name].wait(5)
            time.sleep(0.05)  # the refit asks first and waits
    for thread in threads:
        thread.join(5)
    assert order == ["retrain", "refit"]
