"""The database connection: engine, sessions and the schema-revision check.

SQLite is the single-machine default (WAL journal, a busy timeout, foreign keys on); PostgreSQL
is used when several replicas or cells share one database. The schema is owned by the Alembic
migrations in the ``migrations`` package; code refuses to run on a database that is not at head.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator
from contextlib import closing, contextmanager
from importlib import resources
from pathlib import Path
from typing import Any

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import DatabaseNotReadyError

SQLITE_BUSY_TIMEOUT_S = 30
UPGRADE_HINT = "scanhd db upgrade"


def sqlite_url(path: str | Path) -> str:
    return f"sqlite:///{Path(path).resolve()}"


def make_engine(url: str) -> Engine:
    """An engine for ``url`` with the connection settings this service relies on."""
    if url.startswith("sqlite"):
        engine = create_engine(
            url, connect_args={"timeout": SQLITE_BUSY_TIMEOUT_S, "check_same_thread": False}
        )
        event.listen(engine, "connect", _configure_sqlite)
        return engine
    # pre_ping: a connection dropped by a database restart is replaced instead of failing a request.
    return create_engine(url, pool_pre_ping=True, pool_size=10, max_overflow=10)


def _configure_sqlite(connection: Any, _record: Any) -> None:
    cursor = connection.cursor()
    cursor.execute("PRAGMA journal_mode=WAL")
    cursor.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_S * 1000}")
    cursor.execute("PRAGMA foreign_keys=ON")
    # WAL with synchronous=NORMAL survives a process crash; only a power cut can lose the last
    # commits, and it never corrupts the file.
    cursor.execute("PRAGMA synchronous=NORMAL")
    cursor.close()


def seal_sqlite_file(path: Path) -> None:
    """Checkpoint the WAL into the SQLite file at ``path`` and leave WAL mode, so the file alone
    is the whole database and a plain copy of it is complete (the next engine turns WAL on)."""
    with closing(sqlite3.connect(path)) as database:
        database.execute("PRAGMA journal_mode=DELETE")


def session_factory(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(engine, expire_on_commit=False)


@contextmanager
def transaction(factory: sessionmaker[Session]) -> Iterator[Session]:
    """A session that commits on success and rolls back on any error."""
    with factory() as session, session.begin():
        yield session


def check_connection(engine: Engine) -> None:
    """Run a trivial statement; raises :class:`SQLAlchemyError` when the database does not
    answer (a readiness probe's question)."""
    with engine.connect() as connection:
        connection.execute(text("SELECT 1"))


def alembic_config(url: str) -> Config:
    config = Config()
    config.set_main_option("script_location", str(resources.files("migrations")))
    config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return config


def upgrade(url: str) -> None:
    """Bring the database at ``url`` to the head revision (creating it when empty)."""
    command.upgrade(alembic_config(url), "head")


def head_revision() -> str:
    head = ScriptDirectory.from_config(alembic_config("sqlite://")).get_current_head()
    assert head is not None
    return head


def current_revision(engine: Engine) -> str | None:
    try:
        with engine.connect() as connection:
            return MigrationContext.configure(connection).get_current_revision()
    except SQLAlchemyError as exc:
        raise DatabaseNotReadyError(f"the database cannot be reached ({_first_line(exc)})") from exc


def ensure_at_head(engine: Engine) -> None:
    """Refuse a database whose schema is not the head revision, naming the command that fixes it."""
    current, head = current_revision(engine), head_revision()
    if current != head:
        state = "has no schema" if current is None else f"is at revision {current}"
        raise DatabaseNotReadyError(
            f"the database {engine.url.render_as_string(hide_password=True)} {state}, "
            f"this code needs revision {head}; run `{UPGRADE_HINT}`"
        )


def _first_line(exc: BaseException) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
