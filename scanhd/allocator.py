"""Memory freed after a large photo, or a large reference replaced, goes back to the system.

glibc raises its mmap threshold whenever a large block is freed, so once a large photo has been
decoded, the 16 MB blocks Pillow builds the next one from come from per-thread heaps that keep
them: a worker decoding large photos in its threads stayed hundreds of MB larger for good. A
fixed threshold keeps every block above it mapped on its own and unmapped when it is freed.
"""

from __future__ import annotations

import ctypes

M_MMAP_THRESHOLD = -3  # glibc's mallopt parameter number
MMAP_THRESHOLD_BYTES = 8 * 1024 * 1024
"""Above any buffer a 640x480 request allocates, below the blocks of a large photo."""


def return_large_blocks() -> bool:
    """Fix this process's mmap threshold; False where the C library has no glibc ``mallopt``."""
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the C library this process already runs on
    except (OSError, AttributeError):
        return False
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES))


def release_free_memory() -> bool:
    """Give the free pages of every malloc arena back to the system (glibc ``malloc_trim``): a
    replaced reference of a hundred MB leaves its holes in the arena of the thread that loaded
    it, which the next requests fill only in part. False where there is no glibc."""
    try:
        malloc_trim = ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):
        return False
    return bool(malloc_trim(0))
