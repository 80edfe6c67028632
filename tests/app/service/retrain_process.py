"""A retrain process to kill: it begins a retrain on the database of ``SCANHD_*`` (the lease, its
heartbeat and a running job, as a service's retrain does), prints the job id and waits.

Run as ``python -m tests.app.service.retrain_process``; the test SIGKILLs it mid-run.
"""

from __future__ import annotations

import threading

from app.settings import Settings
from flywheel.retraining import Retrainer
from flywheel.store.database import make_engine, session_factory
from flywheel.store.photos import PhotoStore
from scanhd.encoders import build_encoder
from scanhd.profile import load_profile


def main() -> None:
    settings = Settings()
    sessions = session_factory(make_engine(settings.resolved_database_url()))
    retrainer = Retrainer(
        sessions,
        build_encoder(settings.encoder),
        load_profile(),
        PhotoStore(settings.data_dir / "photos"),
        settings.retrain_policy(),
    )
    started = retrainer.begin("full", "doomed process")
    print(started.job_id, flush=True)
    threading.Event().wait()  # mid-run until killed


if __name__ == "__main__":
    main()
