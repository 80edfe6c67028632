"""How many CPU threads a forward pass may use.

On a small machine shared with other work, torch's intra-op threads spin while they wait for
a busy core: measured on a 2-core machine with one core taken, one MiniLM sentence took
470 ms with two threads and 13 ms with one, and a batch of 200 took 20 ms per sentence
against 3.5 ms. The encoders therefore run their forward passes with one thread by default,
inside :func:`torch_threads`, and restore the process's setting afterwards.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager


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
