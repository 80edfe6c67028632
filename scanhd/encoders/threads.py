"""How many CPU threads a forward pass may use.

On a small machine shared with other work, torch's intra-op threads spin while they wait for
a busy core: measured on a 2-core machine with one core taken, one MiniLM sentence took
470 ms with two threads and 13 ms with one, and a batch of 200 took 20 ms per sentence
against 3.5 ms. The encoders therefore run their forward passes with one thread by default,
inside :func:`torch_threads`, and restore the process's setting afterwards.

An encoder runs one forward pass at a time (a fast tokenizer must not be used by two threads at
once) and takes its :class:`FairLock` per batch. A thread that does background work (a
checker's refit) marks itself with :func:`background`; a waiting thread that is not marked goes
first, so a request or a retrain waits for at most the batch in progress.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from types import TracebackType

_local = threading.local()


@contextmanager
def background() -> Iterator[None]:
    """Mark the calling thread's work as background: it yields the encoders to other threads."""
    previous = getattr(_local, "background", False)
    _local.background = True
    try:
        yield
    finally:
        _local.background = previous


class FairLock:
    """A mutex for one forward pass: waiters are served in the order they asked, except that
    a thread inside :func:`background` waits while any other thread does.

    A plain :class:`threading.Lock` released and taken again by a thread in a loop usually goes
    straight back to that thread, so a waiter can starve until the loop ends (measured: a
    one-sentence encode waited 14 s behind a 3,000-sentence one, batch by batch).
    """

    def __init__(self) -> None:
        self._condition = threading.Condition()
        self._held = False
        self._waiting: dict[bool, deque[object]] = {False: deque(), True: deque()}

    def __enter__(self) -> FairLock:
        is_background = getattr(_local, "background", False)
        turn, queue, others = object(), self._waiting[is_background], self._waiting[False]

        def mine() -> bool:
            return not self._held and queue[0] is turn and (not is_background or not others)

        with self._condition:
            queue.append(turn)
            try:
                self._condition.wait_for(mine)
            except BaseException:
                queue.remove(turn)  # an interrupted waiter must not hold up the ones behind
                self._condition.notify_all()
                raise
            queue.popleft()
            self._held = True
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        with self._condition:
            self._held = False
            self._condition.notify_all()


@contextmanager
def torch_threads(count: int | None) -> Iterator[None]:
    """Run the block with ``count`` torch intra-op threads; ``None`` leaves the setting alone."""
    if count is None:
        yield
        return
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(previous)
