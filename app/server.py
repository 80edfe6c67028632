"""The HTTP server program ``scanhd serve`` replaces itself with once the store is prepared:
``python -m app.server --host H --port P --workers N [--run-worker]`` (with ``--run-worker`` it
also supervises one ``scanhd worker``, :mod:`app.worker.supervised`).

With several workers, uvicorn's supervisor starts each worker (the first ones and every
replacement of one that died) from a multiprocessing *spawn* context: a fresh interpreter that
first re-imports the parent's main module, then torch and the encoder's libraries, before it can
answer the supervisor's health-check ping or load a model. Under the ``scanhd`` command line that
took about 30 s on a busy 2-core machine and forced a 60 s ping timeout, so a worker killed while
the supervisor waited on its ping was noticed only 60 s later. Here the main module is this small
one, and the workers are forked from a forkserver that imported the application and its libraries
once: a replacement answers pings at once and is ready in the time it takes to load the encoder
weights and the model.
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing
import signal
import socket
import sys
from collections.abc import Sequence
from types import FrameType
from typing import Any

import uvicorn
import uvicorn._subprocess
from uvicorn.config import STARTUP_FAILURE
from uvicorn.supervisors.multiprocess import Multiprocess, Process

from app.worker.supervised import WorkerProcess

logger = logging.getLogger("uvicorn.error")

APPLICATION = "app.main:create_app"

WORKER_MODULES = ("app.main", "torch", "sentence_transformers", "open_clip")
"""What a worker imports on its way to serving; the encoders import their libraries only when
they load, so they are named here. The forkserver imports these once, single-threaded, before it
forks any worker (a module that is not installed is skipped)."""

WORKER_HEALTHCHECK_S = 5
"""How long the supervisor waits for a worker's answer to its ping before it kills and replaces
the worker. A forked worker answers from its first moment, so uvicorn's default holds; it also
bounds how late a worker killed in the middle of a ping is noticed (one that dies between pings
is noticed within half a second)."""

LOG_CONFIG: dict[str, Any] = {
    "version": 1,
    "disable_existing_loggers": False,
    "formatters": {"json": {"()": "app.middleware.observability.JsonFormatter"}},
    "handlers": {"stderr": {"class": "logging.StreamHandler", "formatter": "json"}},
    "loggers": {"uvicorn": {"handlers": ["stderr"], "level": "INFO", "propagate": False}},
}


def worker_socket(config: uvicorn.Config) -> socket.socket:
    """A socket bound to the server's address with ``SO_REUSEPORT`` and not yet listening: the
    worker it is handed to listens on it once its application has started, which puts it in
    the kernel's group of listeners on that port only when it can serve."""
    family = socket.AF_INET6 if ":" in config.host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    try:
        sock.bind((config.host, config.port))
    except OSError as error:
        sock.close()
        logger.error(error)
        sys.exit(STARTUP_FAILURE)
    sock.set_inheritable(True)
    return sock


class ReusePortSupervisor(Multiprocess):
    """uvicorn's supervisor with one listening socket per worker instead of one shared by all.

    Workers sharing one socket all wake for each new connection and the one whose event loop
    is least busy takes it, so a busy worker keeps taking keep-alive connections while the other
    idles (7 of 8 went to one worker). With a socket each, the kernel spreads connections over
    the workers by the connection's address. A dead worker's socket is closed here, so new
    connections go to the live workers until its replacement listens on a fresh one.
    """

    def __init__(self, config: uvicorn.Config) -> None:
        super().__init__(config, sockets=[])
        self.worker_sockets: list[socket.socket] = []

    def start_worker(self, slot: int) -> Process:
        """Start a worker on a fresh socket for ``slot`` (an index into ``self.processes``)."""
        sock = worker_socket(self.config)
        if slot < len(self.worker_sockets):
            self.worker_sockets[slot].close()
            self.worker_sockets[slot] = sock
        else:
            self.worker_sockets.append(sock)
        process = Process(self.config, [sock])
        process.start()
        return process

    def init_processes(self) -> None:
        self.processes = [self.start_worker(slot) for slot in range(self.processes_num)]
        logger.info("Uvicorn running on http://%s:%d", self.config.host, self.config.port)

    def keep_subprocess_alive(self) -> None:
        # uvicorn's own loop, except that a replacement gets its slot's fresh socket.
        if self.should_exit.is_set():
            return
        for slot, process in enumerate(self.processes):
            if process.is_alive(timeout=self.config.timeout_worker_healthcheck):
                continue
            process.kill()
            process.join()
            if process.exitcode == STARTUP_FAILURE:
                logger.error(f"Child process [{process.pid}] failed to start, stopping the parent.")
                self.should_exit.set()
                return
            if self.should_exit.is_set():
                return
            logger.info(f"Child process [{process.pid}] died")
            self.processes[slot] = self.start_worker(slot)

    def restart_all(self) -> None:
        logger.warning("Restarting workers on SIGHUP is not supported; stop and start the server.")

    def handle_ttin(self) -> None:
        logger.warning("Adding a worker on SIGTTIN is not supported; restart with --workers.")

    def handle_ttou(self) -> None:
        logger.warning("Removing a worker on SIGTTOU is not supported; restart with --workers.")


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m app.server", description=__doc__)
    parser.add_argument("--host", required=True)
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--workers", type=int, required=True)
    parser.add_argument(
        "--run-worker", action="store_true", help="also run scanhd worker as a supervised child"
    )
    arguments = parser.parse_args(argv)
    config = uvicorn.Config(
        APPLICATION,
        factory=True,
        host=arguments.host,
        port=arguments.port,
        workers=arguments.workers,
        access_log=False,
        log_config=LOG_CONFIG,
        timeout_worker_healthcheck=WORKER_HEALTHCHECK_S,
    )
    worker = None
    if arguments.run_worker:
        # uvicorn raises the SIGTERM it shut down on again once done; exiting on it instead
        # lets the worker be stopped below rather than outlive the server.
        signal.signal(signal.SIGTERM, _exit_cleanly)
        worker = WorkerProcess().start()
    try:
        serve(config)
    finally:
        if worker is not None:
            worker.stop()


def _exit_cleanly(signum: int, frame: FrameType | None) -> None:
    raise SystemExit(0)


def serve(config: uvicorn.Config) -> None:
    if config.workers == 1:
        uvicorn.Server(config).run()
        return
    # uvicorn 0.54 takes its workers' start method from this module attribute (it has no
    # option for it); the version is pinned in pyproject.toml.
    forkserver = multiprocessing.get_context("forkserver")
    forkserver.set_forkserver_preload(list(WORKER_MODULES))
    uvicorn._subprocess.spawn = forkserver  # type: ignore[assignment]
    ReusePortSupervisor(config).run()


if __name__ == "__main__":
    main()
