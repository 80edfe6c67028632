"""Fixtures shared by the storage and service tests: a database on each supported backend."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis.configuration import set_hypothesis_home_dir

from flywheel.store.database import sqlite_url, upgrade
from scanhd.profile import SensorProfile, load_profile
from tests.postgres import (
    INSTALL_HINT,
    REQUIRE_ENV,
    PostgresServer,
    find_binaries,
    running_server,
)

BACKENDS = ("sqlite", "postgresql")


def postgres_unavailable() -> None:
    """Skip the test, or fail it when the run requires PostgreSQL (as CI does)."""
    if os.environ.get(REQUIRE_ENV) == "1":
        pytest.fail(f"{INSTALL_HINT}, and {REQUIRE_ENV}=1 requires it")
    pytest.skip(INSTALL_HINT)


@pytest.fixture(scope="session", autouse=True)
def hypothesis_home(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Hypothesis keeps its examples and caches here rather than in ``./.hypothesis``."""
    home = tmp_path_factory.mktemp("hypothesis")
    set_hypothesis_home_dir(home)
    return home


@pytest.fixture(scope="session")
def postgres_binaries() -> Path:
    binaries = find_binaries()
    if binaries is None:
        postgres_unavailable()
    assert binaries is not None
    return binaries


@pytest.fixture(scope="session")
def postgres(postgres_binaries: Path) -> Iterator[PostgresServer]:
    """One PostgreSQL server for the whole run; every test takes its own database from it."""
    with running_server(postgres_binaries) as server:
        yield server


@pytest.fixture(params=BACKENDS)
def blank_database(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """The URL of a new, empty database: a SQLite file in tmp_path, or a PostgreSQL database."""
    if request.param == "sqlite":
        return sqlite_url(tmp_path / "scanhd.db")
    server: PostgresServer = request.getfixturevalue("postgres")
    return server.create_database()


@pytest.fixture
def backend(blank_database: str) -> str:
    """The URL of a new database migrated to the head revision."""
    upgrade(blank_database)
    return blank_database


@pytest.fixture(scope="session")
def profile() -> SensorProfile:
    return load_profile()
