"""``scanhd worker`` as a child of ``scanhd serve`` on a single machine (``SCANHD_RUN_WORKER``):
started beside the web workers, started again when it dies, stopped with the server."""

from __future__ import annotations

import logging
import subprocess
import sys
import threading

logger = logging.getLogger("uvicorn.error")

RESTART_DELAY_S = 1.0
"""Wait before a dead worker is started again (a worker that cannot start does not spin)."""
STOP_TIMEOUT_S = 30.0
"""How long a stopping worker may take to put its retrain back in the queue before it is
killed (its lease then expires and the next worker retries the job)."""


class WorkerProcess:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._process: subprocess.Popen[bytes] | None = None
        self._watcher = threading.Thread(target=self._watch, name="worker-process", daemon=True)

    def start(self) -> WorkerProcess:
        self._watcher.start()
        return self

    def stop(self) -> None:
        with self._lock:
            self._stopping.set()
            process = self._process
        if process is not None and process.poll() is None:
            process.terminate()
            try:
                process.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        self._watcher.join(timeout=5)

    def _watch(self) -> None:
        while True:
            with self._lock:
                if self._stopping.is_set():
                    return
                # Its own process group: a Ctrl-C meant for the server reaches the worker only
                # through stop(), so it is not restarted by mistake.
                process = subprocess.Popen(
                    [sys.executable, "-m", "app.worker.loop", "--stop-with-parent"],
                    start_new_session=True,
                )
                self._process = process
            logger.info("worker process [%d] started", process.pid)
            while process.poll() is None:
                if self._stopping.wait(0.5):
                    return
            if self._stopping.is_set():
                return
            logger.warning(
                "worker process [%d] ended with %s; starting another",
                process.pid,
                process.returncode,
            )
            self._stopping.wait(RESTART_DELAY_S)
