"""The scope every torch fit runs in: its own seed, one thread, global state restored after."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch


@contextmanager
def torch_fit_scope(seed: int) -> Iterator[None]:
    """Run a training block seeded with ``seed`` on one thread, then restore the caller's state.

    torch modules (``nn.Linear``, torchhd embeddings) draw their initial weights from the global
    generator; forking it makes a fit reproducible from ``seed`` alone and keeps it from shifting
    the random stream of whoever called it.

    The training loops are many small operations. With two threads each one waits on a barrier,
    and whenever another process holds a core that wait dominates: on two cores a 5,000-row MLP
    fit took 10 to 20 times longer with two threads than with one. One thread costs at most a
    factor of about 1.5 on an idle machine and keeps fit times stable enough to compare.
    """
    threads = torch.get_num_threads()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        torch.set_num_threads(1)
        try:
            yield
        finally:
            torch.set_num_threads(threads)
