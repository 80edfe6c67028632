"""Every query lives in ``flywheel.store``'s functions: no module of ``app``, nor of ``flywheel``
outside ``flywheel.store``, builds SQL, runs a statement or writes a row (``add``, ``flush``, ...)
on a session or connection itself."""

from __future__ import annotations

import ast
from pathlib import Path
from types import ModuleType

import pytest

import app
import flywheel

SQL_BUILDERS = {"select", "text", "func", "insert", "update", "delete", "and_", "or_", "aliased"}
"""The statement builders of ``sqlalchemy`` (and ``sqlalchemy.sql``, ``sqlalchemy.orm``) that
only the store may use."""
STATEMENT_CALLS = {"execute", "scalars", "scalar", "get", "get_one", "refresh", "query"}
"""What runs a statement, on a receiver named below."""
WRITE_CALLS = {"add", "add_all", "delete", "flush", "merge"}
"""What writes rows (or queues them for writing), on a receiver named below."""
DATABASE_RECEIVERS = ("session", "connection", "database")
"""Receivers whose name ends in one of these: ``session``, ``self._session``, ``connection``."""


def violations(source: str) -> list[str]:
    """What in ``source`` builds SQL or runs a statement, as ``line: what``, by line."""
    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("sqlalchemy"):
            builders = sorted(alias.name for alias in node.names if alias.name in SQL_BUILDERS)
            found += [(node.lineno, f"imports {node.module}.{name}") for name in builders]
        elif (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id == "sqlalchemy"
            and node.attr in SQL_BUILDERS
        ):
            found.append((node.lineno, f"uses sqlalchemy.{node.attr}"))
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr in STATEMENT_CALLS | WRITE_CALLS
            and ast.unparse(node.func.value).lower().endswith(DATABASE_RECEIVERS)
        ):
            found.append((node.lineno, f"calls {ast.unparse(node.func)}"))
    return [f"{line}: {what}" for line, what in sorted(found)]


def test_the_rule_sees_each_way_of_querying_and_lets_store_calls_pass() -> None:
    source = "\n".join(
        [
            "from sqlalchemy import func, select",
            "from sqlalchemy.sql import text",
            "from sqlalchemy.orm import Session, aliased",
            "import sqlalchemy",
            "sqlalchemy.select(Sample)",
            "session.execute(query)",
            "self._session.scalar(query)",
            "session.get(Sample, sample_id)",
            "connection.execute(statement)",
            "database.execute('PRAGMA journal_mode=DELETE')",
            "session.query(ApiKey)",
            "session.get_one(RecommendationRecord, answer_id)",
            "session.refresh(item)",
            "session.add(job)",
            "self._session.add_all(rows)",
            "session.delete(item)",
            "session.flush()",
            "session.merge(record)",
            # Allowed: a store function, a dict's get, a set's add, the SQLAlchemy error types.
            "from sqlalchemy.exc import SQLAlchemyError",
            "samples.list_samples(session, status=status)",
            "form.get('instruction')",
            "self.retrainer.execute(started)",
            "seen.add(sample_id)",
        ]
    )
    assert violations(source) == [
        "1: imports sqlalchemy.func",
        "1: imports sqlalchemy.select",
        "2: imports sqlalchemy.sql.text",
        "3: imports sqlalchemy.orm.aliased",
        "5: uses sqlalchemy.select",
        "6: calls session.execute",
        "7: calls self._session.scalar",
        "8: calls session.get",
        "9: calls connection.execute",
        "10: calls database.execute",
        "11: calls session.query",
        "12: calls session.get_one",
        "13: calls session.refresh",
        "14: calls session.add",
        "15: calls self._session.add_all",
        "16: calls session.delete",
        "17: calls session.flush",
        "18: calls session.merge",
    ]


def _outside_the_store(package: Path) -> list[Path]:
    store = Path(flywheel.__file__).parent / "store"
    return [path for path in sorted(package.rglob("*.py")) if store not in path.parents]


@pytest.mark.parametrize("package", [app, flywheel], ids=lambda package: package.__name__)
def test_no_module_outside_the_store_builds_sql_runs_a_statement_or_writes(
    package: ModuleType,
) -> None:
    assert package.__file__ is not None
    root = Path(package.__file__).parent
    found = [
        f"{path.relative_to(root.parent)}:{violation}"
        for path in _outside_the_store(root)
        for violation in violations(path.read_text(encoding="utf-8"))
    ]
    assert found == [], "queries belong in flywheel.store's functions:\n" + "\n".join(found)
