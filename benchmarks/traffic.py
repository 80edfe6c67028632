"""A cell's traffic for the soak and the chaos runs: recommends, and feedback on some answers.

Threads, each with one keep-alive connection, send ``POST /v1/recommend`` with the default
world's photos and instructions (each photo numbered, so no two requests send the same bytes:
every one is a new photo to store) until :meth:`Traffic.stop`; every ``feedback_every``-th
answer is followed by ``POST /v1/feedback`` reporting the recommended parameters as used. Each
request is kept as an :class:`Answer` with the ids the service returned, so what the database
holds can be checked against what the load was told was stored.
"""

from __future__ import annotations

import http.client
import itertools
import json
import threading
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.load import CONTENT_TYPE, multipart, numbered
from benchmarks.serving import HOST, REQUEST_TIMEOUT_S

RECONNECT_PAUSE_S = 0.1
"""A client's pause before it connects again after a connection failed (a refused connection
fails at once; without a pause a dead port would be asked thousands of times a second)."""


@dataclass(frozen=True)
class Answer:
    kind: str
    """``recommend`` or ``feedback``."""
    sent_at: float
    """``time.monotonic()`` when the request was sent."""
    seconds: float
    status: int
    """HTTP status, or 0 when the connection failed or the answer did not arrive."""
    id: str | None = None
    """The recommendation or feedback id of a 2xx answer."""
    sample_id: str | None = None
    """The candidate triplet a 2xx feedback became."""

    @property
    def ok(self) -> bool:
        return 200 <= self.status < 300


class Traffic:
    """``concurrency`` threads loading the service at ``port`` as the cell ``key`` until
    :meth:`stop`; :attr:`answers` grows as requests end."""

    def __init__(
        self,
        port: int,
        key: str,
        pairs: Sequence[tuple[str, str]],
        *,
        concurrency: int,
        feedback_every: int,
        numbers: Iterator[int],
    ) -> None:
        self.answers: list[Answer] = []
        self._port = port
        self._key = key
        self._photos = [(Path(path).read_bytes(), instruction) for path, instruction in pairs]
        self._feedback_every = feedback_every
        self._numbers = numbers
        """Shared by every run on one data dir, so no photo repeats across runs."""
        self._answered = itertools.count(1)
        self._stopped = threading.Event()
        self._threads = [
            threading.Thread(target=self._run, name=f"traffic-{i}", daemon=True)
            for i in range(concurrency)
        ]

    def start(self) -> Traffic:
        for thread in self._threads:
            thread.start()
        return self

    def stop(self) -> list[Answer]:
        """Stop sending, wait for the requests in flight; returns every answer."""
        self._stopped.set()
        for thread in self._threads:
            thread.join()
        return self.answers

    def first_good_after(self, moment: float) -> float | None:
        """When the first 2xx recommend sent at or after ``moment`` was answered."""
        ends = [
            answer.sent_at + answer.seconds
            for answer in list(self.answers)
            if answer.kind == "recommend" and answer.ok and answer.sent_at >= moment
        ]
        return min(ends, default=None)

    def _run(self) -> None:
        connection = self._connection()
        try:
            while not self._stopped.is_set():
                number = next(self._numbers)
                photo, instruction = self._photos[number % len(self._photos)]
                body = multipart(numbered(photo, number), instruction)
                answer, content = self._send(connection, "/v1/recommend", body, CONTENT_TYPE)
                if answer.status == 0:
                    connection.close()  # reconnects on the next request, after a pause
                    self._stopped.wait(RECONNECT_PAUSE_S)
                if answer.ok:
                    answer = _with_id(answer, content, "recommendation_id")
                self.answers.append(answer)
                if answer.ok and next(self._answered) % self._feedback_every == 0:
                    self._feedback(connection, content)
        finally:
            connection.close()

    def _feedback(self, connection: http.client.HTTPConnection, recommendation: bytes) -> None:
        answer = json.loads(recommendation)
        used = {name: choice["value"] for name, choice in answer["parameters"].items()}
        body = {"recommendation_id": answer["recommendation_id"], "parameters_used": used}
        content = json.dumps({**body, "outcome": "ok"}).encode()
        sent, reply = self._send(connection, "/v1/feedback", content, "application/json")
        if sent.status == 0:
            connection.close()
        if sent.ok:
            stored = json.loads(reply)
            sent = Answer(
                "feedback",
                sent.sent_at,
                sent.seconds,
                sent.status,
                stored["feedback_id"],
                stored["sample_id"],
            )
        self.answers.append(sent)

    def _send(
        self, connection: http.client.HTTPConnection, path: str, body: bytes, content_type: str
    ) -> tuple[Answer, bytes]:
        kind = path.rsplit("/", 1)[1]
        headers = {"X-API-Key": self._key, "Content-Type": content_type}
        started = time.monotonic()
        try:
            connection.request("POST", path, body=body, headers=headers)
            response = connection.getresponse()
            content = response.read()
        except (OSError, http.client.HTTPException):
            return Answer(kind, started, time.monotonic() - started, 0), b""
        return Answer(kind, started, time.monotonic() - started, response.status), content

    def _connection(self) -> http.client.HTTPConnection:
        return http.client.HTTPConnection(HOST, self._port, timeout=REQUEST_TIMEOUT_S)


def _with_id(answer: Answer, content: bytes, name: str) -> Answer:
    stored: dict[str, Any] = json.loads(content)
    return Answer(answer.kind, answer.sent_at, answer.seconds, answer.status, stored[name])


def failures(answers: Sequence[Answer]) -> Counter[int]:
    """Requests that got no 2xx answer, by status (0: no answer)."""
    return Counter(answer.status for answer in answers if not answer.ok)


def describe_failures(counts: Counter[int]) -> str:
    return ", ".join(
        f"{count} x {status or 'no answer'}" for status, count in sorted(counts.items())
    )
