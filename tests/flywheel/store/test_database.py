import sqlite3
from contextlib import closing
from datetime import UTC, datetime, timedelta, timezone
from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect, text
from sqlalchemy.exc import IntegrityError, SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import DatabaseNotReadyError
from flywheel.store.database import (
    UPGRADE_HINT,
    check_connection,
    current_revision,
    ensure_at_head,
    head_revision,
    make_engine,
    seal_sqlite_file,
    session_factory,
    sqlite_url,
    transaction,
    upgrade,
)
from flywheel.store.models import ActiveModel, ApiKey, Base


def test_upgrade_brings_a_blank_database_to_head_and_is_repeatable(blank_database: str) -> None:
    engine = make_engine(blank_database)
    try:
        assert current_revision(engine) is None
        upgrade(blank_database)
        upgrade(blank_database)
        assert current_revision(engine) == head_revision()
        ensure_at_head(engine)
    finally:
        engine.dispose()


def test_a_database_without_the_schema_is_refused_naming_the_fix(blank_database: str) -> None:
    engine = make_engine(blank_database)
    try:
        with pytest.raises(DatabaseNotReadyError, match="has no schema") as caught:
            ensure_at_head(engine)
    finally:
        engine.dispose()
    assert UPGRADE_HINT in str(caught.value)
    assert head_revision() in str(caught.value)


def test_a_database_at_another_revision_is_refused(backend: str) -> None:
    engine = make_engine(backend)
    try:
        with engine.begin() as connection:
            connection.execute(text("UPDATE alembic_version SET version_num = 'ffff'"))
        with pytest.raises(DatabaseNotReadyError, match="is at revision ffff") as caught:
            ensure_at_head(engine)
    finally:
        engine.dispose()
    assert UPGRADE_HINT in str(caught.value)


def test_the_models_agree_with_the_migrated_schema(backend: str) -> None:
    engine = make_engine(backend)
    try:
        with engine.connect() as connection:
            differences = compare_metadata(MigrationContext.configure(connection), Base.metadata)
    finally:
        engine.dispose()
    assert differences == []


def test_review_items_are_found_by_their_recommendation_through_an_index(backend: str) -> None:
    """Every stored answer looks up the open item of its recommendation; without an index that
    is a scan of the whole queue, which only grows."""
    engine = make_engine(backend)
    try:
        indexes = inspect(engine).get_indexes("review_items")
    finally:
        engine.dispose()
    assert ["recommendation_id"] in [index["column_names"] for index in indexes]


def test_an_unreachable_database_is_not_ready() -> None:
    engine = make_engine("postgresql+psycopg://postgres@127.0.0.1:1/absent?connect_timeout=2")
    try:
        with pytest.raises(DatabaseNotReadyError, match="cannot be reached"):
            current_revision(engine)
    finally:
        engine.dispose()


def test_a_reachable_database_answers_and_an_unreachable_one_raises(backend: str) -> None:
    engine = make_engine(backend)
    absent = make_engine("postgresql+psycopg://postgres@127.0.0.1:1/absent?connect_timeout=2")
    try:
        check_connection(engine)
        with pytest.raises(SQLAlchemyError):
            check_connection(absent)
    finally:
        engine.dispose()
        absent.dispose()


def test_a_sealed_sqlite_file_is_the_whole_database_out_of_wal_mode(tmp_path: Path) -> None:
    path = tmp_path / "sealed.db"
    upgrade(sqlite_url(path))
    engine = make_engine(sqlite_url(path))
    try:
        with transaction(session_factory(engine)) as session:
            session.add(ApiKey(name="k", role="cell", prefix="p1", secret_sha256="0" * 64))
    finally:
        engine.dispose()
    seal_sqlite_file(path)
    assert not path.with_name("sealed.db-wal").exists()
    copy = tmp_path / "copy" / "sealed.db"
    copy.parent.mkdir()
    copy.write_bytes(path.read_bytes())
    with closing(sqlite3.connect(copy)) as database:
        assert database.execute("PRAGMA journal_mode").fetchone() == ("delete",)
        assert database.execute("SELECT name FROM api_keys").fetchall() == [("k",)]


def test_sqlite_runs_with_wal_and_foreign_keys(tmp_path: Path) -> None:
    url = sqlite_url(tmp_path / "pragmas.db")
    upgrade(url)
    engine = make_engine(url)
    try:
        with engine.connect() as connection:
            assert connection.execute(text("PRAGMA journal_mode")).scalar() == "wal"
            assert connection.execute(text("PRAGMA foreign_keys")).scalar() == 1
            assert connection.execute(text("PRAGMA busy_timeout")).scalar() == 30_000
    finally:
        engine.dispose()


def test_timestamps_come_back_as_aware_utc(sessions: sessionmaker[Session]) -> None:
    created = datetime(2026, 12, 14, 19, 30, tzinfo=timezone(timedelta(hours=2)))
    with transaction(sessions) as session:
        session.add(
            ApiKey(name="k", role="cell", prefix="p1", secret_sha256="0" * 64, created_at=created)
        )
    with sessions() as session:
        row = session.query(ApiKey).one()
    assert row.created_at == created
    assert row.created_at.tzinfo is not None
    assert row.created_at.utcoffset() == timedelta(0)
    assert row.created_at == datetime(2026, 12, 14, 17, 30, tzinfo=UTC)


def test_naive_timestamps_are_refused(sessions: sessionmaker[Session]) -> None:
    with pytest.raises(Exception, match="timezone-aware"), transaction(sessions) as session:
        session.add(
            ApiKey(
                name="k",
                role="cell",
                prefix="p2",
                secret_sha256="0" * 64,
                created_at=datetime(2026, 1, 1),
            )
        )
        session.flush()


def test_foreign_keys_are_enforced(sessions: sessionmaker[Session]) -> None:
    with pytest.raises(IntegrityError), transaction(sessions) as session:
        session.add(ActiveModel(id=1, version="no-such-version", activated_by="test"))
        session.flush()
