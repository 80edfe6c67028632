"""Decoding photos as a worker meets them: a 640x480 photo beside 40 MP JPEG and PNG ones.

Run with ``make bench`` (Linux: memory is read from ``/proc``). Every photo is decoded in a fresh
child process, in threads warmed on the 640x480 photo, the way ``/v1/recommend`` decodes it: to
the lite encoder's decode size, then described, in a process whose freed large blocks go back
to the system (:mod:`scanhd.allocator`). Per photo it prints the time of decoding and describing
one (median of three), how far one raised the child's resident memory at its peak, and how much
stayed resident after three rounds of four at once; the 40 MP photos also as they were decoded
before (full size, default allocator), for comparison.

The 40 MP photos (7296x5472) are the 640x480 one enlarged, so they compress like a photo and stay
under the default 10 MB upload limit.
"""

from __future__ import annotations

import argparse
import gc
import io
import multiprocessing
import statistics
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from PIL import Image

from benchmarks.figures import at_most, row, section
from flywheel.knowledge.objects import OBJECTS
from flywheel.synth.photos import VIEWS, encode_jpeg, prepare_instance, render_photo
from scanhd.allocator import return_large_blocks
from scanhd.encoders.lite import LiteEncoder
from scanhd.images import decode_image

LARGE_SIZE = (7296, 5472)
ROUNDS = 3
THREADS = 4
# (time in ms, peak MB): a JPEG is scaled in its decoder; a PNG is inflated whole, 4 bytes a pixel.
TARGETS = {
    "40 MP JPEG": (at_most(250), at_most(50)),
    "40 MP PNG": (at_most(1000), at_most(200)),
}


def photos() -> dict[str, bytes]:
    """A rendered 640x480 JPEG and its 40 MP JPEG and PNG enlargements."""
    rng = np.random.default_rng(0)
    small = encode_jpeg(render_photo(prepare_instance(OBJECTS[0], rng), VIEWS[0], rng))
    large = Image.open(io.BytesIO(small)).resize(LARGE_SIZE, Image.Resampling.BICUBIC)
    encoded = {"640x480 JPEG": small}
    for fmt, options in (("JPEG", {"quality": 90}), ("PNG", {"compress_level": 6})):
        buffer = io.BytesIO()
        large.save(buffer, format=fmt, **options)
        encoded[f"40 MP {fmt}"] = buffer.getvalue()
    return encoded


def _resident_mb(field: str) -> float:
    """``VmRSS`` (now) or ``VmHWM`` (peak since the last reset) of this process, in MB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(f"{field}:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"/proc/self/status has no {field}")


def _measure(data: bytes, warm_up: bytes, as_before: bool) -> tuple[float, float, float]:
    """In a fresh process: (median seconds, peak MB added by one photo, MB still added after
    rounds of :data:`THREADS` photos at once in threads, as a worker's requests run)."""
    if not as_before:
        return_large_blocks()  # as every service worker does when it starts
    encoder = LiteEncoder()
    min_size = None if as_before else encoder.decode_size

    def answer(photo: bytes) -> None:
        encoder.encode_images([decode_image(photo, min_size=min_size)])

    with ThreadPoolExecutor(THREADS) as threads:
        list(threads.map(answer, [warm_up] * 2 * THREADS))
        gc.collect()
        Path("/proc/self/clear_refs").write_text("5")  # resets the peak (VmHWM) to the present
        before = _resident_mb("VmRSS")
        seconds = []
        for _ in range(ROUNDS):
            start = time.perf_counter()
            threads.submit(answer, data).result()
            seconds.append(time.perf_counter() - start)
        peak = _resident_mb("VmHWM") - before
        for _ in range(ROUNDS):
            list(threads.map(answer, [data] * THREADS + [warm_up] * 4 * THREADS))
    gc.collect()
    return statistics.median(seconds), peak, _resident_mb("VmRSS") - before


def measure(data: bytes, warm_up: bytes, *, as_before: bool = False) -> tuple[float, float, float]:
    """:func:`_measure` in a child process of its own."""
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        return pool.apply(_measure, (data, warm_up, as_before))


def main() -> None:
    argparse.ArgumentParser(description=__doc__).parse_args()
    encoded = photos()
    warm_up = encoded["640x480 JPEG"]
    section("photo decoding (to the lite encoder's size, then described), per photo")
    for name, data in encoded.items():
        large = name.startswith("40 MP")
        seconds, peak_mb, lasting_mb = measure(data, warm_up)
        label = f"{name} ({len(data) // 1024} KB)"
        time_target, peak_target = TARGETS.get(name, (None, None))
        row(f"{label}: time", 1e3 * seconds, "ms", time_target)
        row(f"{label}: peak memory added", peak_mb, "MB", peak_target)
        row(f"{label}: still added after {ROUNDS}x{THREADS} at once", lasting_mb, "MB", at_most(50))
        if large:
            seconds, peak_mb, lasting_mb = measure(data, warm_up, as_before=True)
            row("  as before (full size): time", 1e3 * seconds, "ms")
            row("  as before (full size): peak memory added", peak_mb, "MB")
            row("  as before (full size): still added after", lasting_mb, "MB")


if __name__ == "__main__":
    main()
