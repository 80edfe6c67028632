"""A PostgreSQL outage is a few log lines: its start with the cause, summaries, its end."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from httpx import Response

from app.worker.loop import POLL_S
from flywheel.store.database import upgrade
from tests.app.service.conftest import Artifact, register, role_keys, running, worker_beside
from tests.postgres import running_server

SUMMARY_S = 1.0
OUTAGE_S = 6.0


def wait_until(condition: Callable[[], bool], within_s: float) -> None:
    deadline = time.monotonic() + within_s
    while not condition():
        assert time.monotonic() < deadline, f"not within {within_s} s"
        time.sleep(0.1)


def test_an_outage_is_logged_once_when_it_starts_summarised_and_once_when_it_ends(
    postgres_binaries: Path, tmp_path: Path, model: Artifact, caplog: pytest.LogCaptureFixture
) -> None:
    # A server of its own: the shared one must stay up for the other tests.
    with running_server(postgres_binaries) as server:
        url = server.create_database()
        upgrade(url)
        register(url, model, active=model.version)
        settings = {"model_poll_seconds": 0.2, "database_outage_summary_seconds": SUMMARY_S}
        with (
            running(url, tmp_path / "data", role_keys(url), **settings) as service,
            worker_beside(service),  # sharing the service's outage log
        ):
            scanhd_logger = logging.getLogger("scanhd")  # it does not propagate to the root
            scanhd_logger.addHandler(caplog.handler)
            try:
                admin = service.headers("admin")

                def models() -> Response:
                    return service.client.get("/v1/models", headers=admin)

                assert models().status_code == 200
                server.stop()
                answers = [models() for _ in range(5)]
                time.sleep(OUTAGE_S)  # the model follower and the worker's loops keep trying
                server.start()
                while (answer := models()).status_code != 200:
                    answers.append(answer)
                    time.sleep(0.2)
                wait_until(
                    lambda: any(
                        r.getMessage() == "database available again" for r in caplog.records
                    ),
                    within_s=5,
                )
            finally:
                scanhd_logger.removeHandler(caplog.handler)

    assert [answer.status_code for answer in answers] == [503] * len(answers)
    assert all(answer.json()["error"]["code"] == "database_unavailable" for answer in answers)
    records = [r for r in caplog.records if r.name != "scanhd.access"]
    assert not [r for r in records if r.exc_info], "no traceback while the database is down"
    started = [r for r in records if r.getMessage().startswith("database unavailable")]
    assert len(started) == 1
    assert started[0].levelno == logging.WARNING
    assert len(started[0].getMessage()) > len("database unavailable: ")  # names the cause
    summaries = [r for r in records if r.getMessage() == "database still unavailable"]
    assert 1 <= len(summaries) <= OUTAGE_S / SUMMARY_S + 2
    ended = [r for r in records if r.getMessage() == "database available again"]
    assert len(ended) == 1
    failures = ended[0].fields["failures"]  # type: ignore[attr-defined]
    assert failures["request"] == len(answers)
    assert failures["model follower"] >= OUTAGE_S / 0.2 / 2
    # Backing off 1, 2, 4 ... s, the worker's loops try a handful of times, not once a second.
    for loop in ("retrain", "consistency reference"):
        assert 1 <= failures[loop] <= 4 < OUTAGE_S / POLL_S, failures
    # Nothing else warned once per attempt: every warning is the start or a summary.
    warnings = [r for r in records if r.levelno >= logging.WARNING]
    assert warnings == started + summaries
