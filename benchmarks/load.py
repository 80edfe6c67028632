"""The service benchmark's load generator, run in a process of its own as a cell's is.

``python -m benchmarks.load`` reads a :class:`Plan` as JSON on stdin, keeps ``concurrency``
keep-alive connections busy with multipart ``POST`` requests for ``seconds`` and prints one JSON
:class:`Outcome` on stdout. Every request carries a photo whose bytes no earlier request sent
(a JPEG comment segment numbers it, the pixels stay the same), as every part a cell photographs
is new to the service: each one is hashed, written and recorded. A connection refused with 503
waits out its ``Retry-After`` before it sends again, as a cell would.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import struct
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import httpx

BOUNDARY = "scanhd-bench-boundary"
CONTENT_TYPE = f"multipart/form-data; boundary={BOUNDARY}"
REQUEST_TIMEOUT_S = 30.0
ONE_CONNECTION = httpx.Limits(max_connections=1, max_keepalive_connections=1)


@dataclass(frozen=True)
class Plan:
    url: str
    """Base URL of the service, ``http://127.0.0.1:PORT``."""
    key: str
    concurrency: int
    seconds: float
    pairs: list[tuple[str, str]]
    """(JPEG path, instruction) pairs, sent in turn."""
    path: str = "/v1/recommend"


@dataclass
class Outcome:
    wall_s: float = 0.0
    client_cpu_s: float = 0.0
    seconds: list[float] = field(default_factory=list)
    """Latency of each request, in the order they ended."""
    statuses: list[int] = field(default_factory=list)
    """HTTP status of each request (0: no answer)."""
    flagged: list[bool] = field(default_factory=list)
    """Per answered (200) request: whether it was ``review_recommended``."""
    answered_seconds: list[float] = field(default_factory=list)
    """Per answered (200) request, in the order of :attr:`flagged`: its latency."""
    retry_after: int = 0
    """503 answers that carried ``Retry-After``."""
    stages_ms: dict[str, float] = field(default_factory=dict)
    """Sums of the ``Server-Timing`` stages over the answered requests."""


def numbered(photo: bytes, number: int) -> bytes:
    """The JPEG with a comment segment after its start marker that holds ``number``."""
    comment = f"bench {number}".encode()
    return photo[:2] + b"\xff\xfe" + struct.pack(">H", len(comment) + 2) + comment + photo[2:]


def multipart(photo: bytes, instruction: str) -> bytes:
    """The body a cell's HTTP client sends: the instruction, then the photo as a file."""
    return b"".join(
        (
            f"--{BOUNDARY}\r\n"
            'Content-Disposition: form-data; name="instruction"\r\n\r\n'
            f"{instruction}\r\n"
            f"--{BOUNDARY}\r\n"
            'Content-Disposition: form-data; name="image"; filename="photo.jpg"\r\n'
            "Content-Type: image/jpeg\r\n\r\n".encode(),
            photo,
            f"\r\n--{BOUNDARY}--\r\n".encode(),
        )
    )


async def run(plan: Plan) -> Outcome:
    photos = [(Path(path).read_bytes(), instruction) for path, instruction in plan.pairs]
    outcome = Outcome()
    numbers = itertools.count()
    headers = {"X-API-Key": plan.key, "Content-Type": CONTENT_TYPE}
    deadline = time.perf_counter() + plan.seconds

    async def connection() -> None:
        # A client per connection: one pool shared by 32 connections cost the client 3 ms of
        # CPU per request and set the tail it measured (p99 430 ms against a bare endpoint).
        async with httpx.AsyncClient(
            base_url=plan.url, limits=ONE_CONNECTION, timeout=REQUEST_TIMEOUT_S
        ) as client:
            while time.perf_counter() < deadline:
                number = next(numbers)
                photo, instruction = photos[number % len(photos)]
                body = multipart(numbered(photo, number), instruction)
                started = time.perf_counter()
                try:
                    response = await client.post(plan.path, content=body, headers=headers)
                except httpx.HTTPError:
                    outcome.seconds.append(time.perf_counter() - started)
                    outcome.statuses.append(0)
                    continue
                seconds = time.perf_counter() - started
                outcome.seconds.append(seconds)
                outcome.statuses.append(response.status_code)
                if response.status_code == 503 and "retry-after" in response.headers:
                    outcome.retry_after += 1
                    # A cell told when to retry waits that long, as this client does.
                    await asyncio.sleep(float(response.headers["retry-after"]))
                if response.status_code == 200:
                    outcome.flagged.append(bool(response.json().get("review_recommended")))
                    outcome.answered_seconds.append(seconds)
                    _add_stages(outcome.stages_ms, response.headers.get("server-timing", ""))

    cpu, wall = time.process_time(), time.perf_counter()
    await asyncio.gather(*(connection() for _ in range(plan.concurrency)))
    outcome.wall_s = time.perf_counter() - wall
    outcome.client_cpu_s = time.process_time() - cpu
    return outcome


def _add_stages(totals: dict[str, float], header: str) -> None:
    for part in header.split(","):
        name, _, duration = part.strip().partition(";dur=")
        if name and duration:
            totals[name] = totals.get(name, 0.0) + float(duration)


def main() -> None:
    spec = json.load(sys.stdin)
    plan = Plan(**{**spec, "pairs": [tuple(pair) for pair in spec["pairs"]]})
    json.dump(asdict(asyncio.run(run(plan))), sys.stdout)


if __name__ == "__main__":
    main()
