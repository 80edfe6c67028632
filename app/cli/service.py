"""The service's commands: ``serve``, ``worker``, ``db upgrade``, ``keys create|revoke|list``."""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from app.bootstrap import bake, prepare
from app.healthcheck import probe
from app.settings import Settings, get_settings
from flywheel.store import keys
from flywheel.store.database import (
    ensure_at_head,
    make_engine,
    session_factory,
    transaction,
    upgrade,
)
from flywheel.store.vocabulary import Role
from scanhd.errors import ScanHDError


class CommandError(ScanHDError):
    """A service command that cannot do what it was asked."""


def add_service_commands(commands: Any) -> None:
    serve = commands.add_parser("serve", help="run the HTTP service (first start trains a model)")
    serve.add_argument("--host", help="address to bind (default 127.0.0.1, SCANHD_HOST)")
    serve.add_argument("--port", type=int, help="port (default 8000, SCANHD_PORT)")
    serve.add_argument("--workers", type=int, help="worker processes (SCANHD_WORKERS)")
    serve.add_argument("--quiet", action="store_true", help="no progress bars on first start")
    serve.set_defaults(handler=_serve)

    worker = commands.add_parser(
        "worker",
        help="run retrains, the checks' reference fits and the live review triage (one beside "
        "API replicas started with SCANHD_RUN_WORKER=false)",
    )
    worker.set_defaults(handler=_worker)

    first_start = commands.add_parser(
        "prepare",
        help="what serve does before serving, then exit: migrate, put a first model in place, "
        "create the admin key (once, before several replicas start)",
    )
    first_start.add_argument("--quiet", action="store_true", help="no progress bars")
    first_start.set_defaults(handler=_prepare)

    bake_model = commands.add_parser(
        "bake", help="train the first start's default model into a directory ahead of time"
    )
    bake_model.add_argument(
        "--out", required=True, type=Path, help="the bundle (SCANHD_FIRST_START_BUNDLE reads it)"
    )
    bake_model.add_argument("--quiet", action="store_true", help="no progress bars")
    bake_model.set_defaults(handler=_bake)

    health = commands.add_parser(
        "healthcheck", help="exit 0 when the service on SCANHD_HOST:SCANHD_PORT is ready"
    )
    health.set_defaults(handler=_healthcheck)

    database = commands.add_parser("db", help="database schema")
    database_commands = database.add_subparsers(required=True, metavar="ACTION")
    database_upgrade = database_commands.add_parser("upgrade", help="migrate to the head revision")
    database_upgrade.set_defaults(handler=_db_upgrade)

    api_keys = commands.add_parser("keys", help="API keys")
    key_commands = api_keys.add_subparsers(required=True, metavar="ACTION")
    create = key_commands.add_parser("create", help="create a key and print it once")
    create.add_argument("--role", required=True, choices=[role.value for role in Role])
    create.add_argument("--name", required=True, help="who or what uses the key")
    create.add_argument(
        "--all-cells",
        action="store_true",
        help="a cell key that reads, and reports on, every cell's recommendations (by default a "
        "cell key sees only its own)",
    )
    create.set_defaults(handler=_keys_create)
    revoke = key_commands.add_parser("revoke", help="revoke a key")
    revoke.add_argument("key", help="the key's prefix (see `keys list`) or its name")
    revoke.set_defaults(handler=_keys_revoke)
    listing = key_commands.add_parser("list", help="list keys (never their secrets)")
    listing.set_defaults(handler=_keys_list)


def _serve(arguments: argparse.Namespace) -> None:
    for option in ("host", "port", "workers"):
        value = getattr(arguments, option)
        if value is not None:
            os.environ[f"SCANHD_{option.upper()}"] = str(value)  # the workers read the same env
    settings = command_settings()
    _prepare_and_show_key(settings, arguments.quiet)
    if settings.workers > 1 or settings.run_worker:  # several processes count into /metrics
        metrics_dir = settings.data_dir / "metrics"
        shutil.rmtree(metrics_dir, ignore_errors=True)
        metrics_dir.mkdir(parents=True)
        os.environ["PROMETHEUS_MULTIPROC_DIR"] = str(metrics_dir.resolve())
    sys.stdout.flush()
    sys.stderr.flush()
    # The server starts in a fresh interpreter that imports only what serving needs (see
    # app.server); the command line's modules and the first start's training stay behind.
    server = [sys.executable, "-m", "app.server", "--host", settings.host]
    server += ["--port", str(settings.port), "--workers", str(settings.workers)]
    if settings.run_worker:
        server.append("--run-worker")
    os.execv(sys.executable, server)


def _prepare(arguments: argparse.Namespace) -> None:
    _prepare_and_show_key(command_settings(), arguments.quiet)


def _prepare_and_show_key(settings: Settings, quiet: bool) -> None:
    prepared = prepare(settings, progress=not quiet)
    if prepared.admin_key is not None:
        print(
            f"admin API key (shown once, store it now): {prepared.admin_key}\n"
            "create keys for cells and reviewers with `scanhd keys create --role R --name N`",
            flush=True,
        )


def _worker(arguments: argparse.Namespace) -> None:
    from app.worker.loop import run_worker  # the encoder's libraries only for this command

    run_worker(command_settings())


def _bake(arguments: argparse.Namespace) -> None:
    model = bake(command_settings(), arguments.out, progress=not arguments.quiet)
    print(f"model {model.version} baked into {arguments.out}")


def _healthcheck(arguments: argparse.Namespace) -> None:
    settings = command_settings()
    problem = probe(settings.host, settings.port)
    if problem is not None:
        raise CommandError(problem)


def _db_upgrade(arguments: argparse.Namespace) -> None:
    settings = command_settings()
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    upgrade(settings.resolved_database_url())
    print("database at the head revision")


def _keys_create(arguments: argparse.Namespace) -> None:
    def create(session: Session) -> str:
        row, plain = keys.create_key(
            session, Role(arguments.role), arguments.name, sees_all_cells=arguments.all_cells
        )
        scope = ", every cell's recommendations" if row.sees_all_cells else ""
        return (
            f"{plain}\n(role {row.role}{scope}, name {row.name}, prefix {row.prefix}; shown once)"
        )

    print_committed(create)


def _keys_revoke(arguments: argparse.Namespace) -> None:
    def revoke(session: Session) -> str:
        row = keys.revoke_key(session, arguments.key)
        return f"revoked key {row.prefix} ({row.name}, role {row.role})"

    print_committed(revoke)


def _keys_list(arguments: argparse.Namespace) -> None:
    with _session() as session:
        for row in keys.list_keys(session):
            state = f"revoked {row.revoked_at:%Y-%m-%d}" if row.revoked_at else "active"
            grant = "  (all cells)" if row.sees_all_cells else ""
            print(f"{row.prefix}  {row.role:<8}  {state:<18}  {row.name}{grant}")


def command_settings() -> Settings:
    try:
        return get_settings()
    except ValueError as exc:
        raise CommandError(f"invalid SCANHD_* setting: {exc}") from exc


@contextmanager
def database_sessions() -> Iterator[sessionmaker[Session]]:
    """Sessions on the configured database, after checking its schema."""
    engine = make_engine(command_settings().resolved_database_url())
    try:
        ensure_at_head(engine)
        yield session_factory(engine)
    finally:
        engine.dispose()


def print_committed(change: Callable[[Session], str]) -> None:
    """Make ``change`` in a transaction on the configured database and print what it returns
    once the transaction is committed, so that what the output shows (a new key) is stored even
    when the output's reader goes away mid-line (``scanhd keys create ... | head -1``)."""
    with _session() as session:
        report = change(session)
    print(report)


@contextmanager
def _session() -> Iterator[Session]:
    """A committed transaction on the configured database, after checking its schema."""
    with database_sessions() as sessions, transaction(sessions) as session:
        yield session
