"""A worker to kill mid-retrain: it claims the queued retrain on the database of ``SCANHD_*``
as ``scanhd worker`` does (the lease, its heartbeat, the job marked running), prints the job id
and waits.

Run as ``python -m tests.app.service.retrain_process``; the test SIGKILLs it mid-run.
"""

from __future__ import annotations

import threading

from app.settings import Settings
from flywheel.retraining import claim
from flywheel.store.database import make_engine, session_factory


def main() -> None:
    settings = Settings()
    sessions = session_factory(make_engine(settings.resolved_database_url()))
    started = claim(sessions, settings.retrain_policy(), "doomed worker")
    print(started.job_id if started else "", flush=True)
    threading.Event().wait()  # mid-run until killed


if __name__ == "__main__":
    main()
