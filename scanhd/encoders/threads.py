"""How many CPU threads a forward pass may use.

On a small machine shared with other work, torch's intra-op threads spin while they wait for
a busy core: measured on a 2-core machine with one core taken, one MiniLM sentence took
470 ms with two threads and 13 ms with one, and a batch of 200 took 20 ms per sentence
against 3.5 ms. The encoders therefore run their forward passes with one thread by default,
inside :func:`torch_threads`, and restore the process's setting afterwards.

An encoder runs one forward pass at a time (a fast tokenizer must not be used by two threads at
once) and takes its :class:`FairLock` per batch, so a long encode in the background (a
checker's refit, at low priority) keeps a request or a retrain waiting for one batch only.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import TracebackType


class FairLock:
    """A mutex handed to its waiters in the order they asked for it.

    A plain :class:`threading.Lock` released and taken again by a thread in a loop usually goes
    straight back to that thread, so a waiter can starve until the loop ends (measured: a
    one-sentence encode waited 14 s behind a 3,000-sentence one, batch by batch).
    """

    def __init__(self) -> None:
        self._condition = threading.Condition()
        self._next_ticket = 0
        self._serving = 0

    def __enter__(self) -> FairLock:
        with self._condition:
            ticket = self._next_ticket
            self._next_ticket += 1
            self._condition.wait_for(lambda: self._serving == ticket)
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        with self._condition:
            self._serving += 1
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
