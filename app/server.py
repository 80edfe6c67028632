"""The HTTP server program ``scanhd serve`` replaces itself with once the store is prepared:
``python -m app.server --host H --port P --workers N``.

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
import multiprocessing
from collections.abc import Sequence
from typing import Any

import uvicorn
import uvicorn._subprocess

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
    "formatters": {"json": {"()": "app.observability.JsonFormatter"}},
    "handlers": {"stderr": {"class": "logging.StreamHandler", "formatter": "json"}},
    "loggers": {"uvicorn": {"handlers": ["stderr"], "level": "INFO", "propagate": False}},
}


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m app.server", description=__doc__)
    parser.add_argument("--host", required=True)
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--workers", type=int, required=True)
    arguments = parser.parse_args(argv)
    if arguments.workers > 1:
        # uvicorn 0.54 takes its workers' start method from this module attribute (it has no
        # option for it); the version is pinned in pyproject.toml.
        forkserver = multiprocessing.get_context("forkserver")
        forkserver.set_forkserver_preload(list(WORKER_MODULES))
        uvicorn._subprocess.spawn = forkserver  # type: ignore[assignment]
    uvicorn.run(
        APPLICATION,
        factory=True,
        host=arguments.host,
        port=arguments.port,
        workers=arguments.workers,
        access_log=False,
        log_config=LOG_CONFIG,
        timeout_worker_healthcheck=WORKER_HEALTHCHECK_S,
    )


if __name__ == "__main__":
    main()
