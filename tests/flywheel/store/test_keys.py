import hashlib

import pytest
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import (
    AuthenticationError,
    ConflictError,
    InvalidInputError,
    NotFoundError,
    PermissionDeniedError,
)
from flywheel.store import keys
from flywheel.store.database import transaction
from flywheel.store.models import ApiKey


def test_a_created_key_authenticates_as_its_role(sessions: sessionmaker[Session]) -> None:
    with transaction(sessions) as session:
        row, plain = keys.create_key(session, "reviewer", "  alice  ")
    with sessions() as session:
        caller = keys.authenticate(session, plain)
    assert caller == keys.Caller(row.id, "alice", "reviewer")
    assert plain.startswith(f"shd_{row.prefix}_")


def test_only_a_hash_of_the_key_is_stored(sessions: sessionmaker[Session]) -> None:
    with transaction(sessions) as session:
        _, plain = keys.create_key(session, "cell", "cell-1")
    with sessions() as session:
        stored = session.execute(select(ApiKey.__table__)).one()
    assert stored.secret_sha256 == hashlib.sha256(plain.encode()).hexdigest()
    secret = plain.split("_", 2)[2]
    assert not any(secret in str(value) for value in stored)


@pytest.mark.parametrize(
    "presented",
    [None, "", "not-a-key", "shd_unknown_secret", "shd__", "xyz_a_b"],
)
def test_missing_or_malformed_keys_are_refused(
    sessions: sessionmaker[Session], presented: str | None
) -> None:
    with transaction(sessions) as session:
        keys.create_key(session, "cell", "cell-1")
    with sessions() as session, pytest.raises(AuthenticationError):
        keys.authenticate(session, presented)


def test_a_key_with_the_right_prefix_but_wrong_secret_is_refused(
    sessions: sessionmaker[Session],
) -> None:
    with transaction(sessions) as session:
        row, plain = keys.create_key(session, "cell", "cell-1")
    with sessions() as session, pytest.raises(AuthenticationError):
        keys.authenticate(session, f"shd_{row.prefix}_{plain.split('_', 2)[2][::-1]}")


def test_revoked_keys_are_refused(sessions: sessionmaker[Session]) -> None:
    with transaction(sessions) as session:
        row, plain = keys.create_key(session, "cell", "cell-1")
    with transaction(sessions) as session:
        revoked = keys.revoke_key(session, row.prefix)
    assert revoked.revoked_at is not None
    with sessions() as session, pytest.raises(AuthenticationError):
        keys.authenticate(session, plain)
    with transaction(sessions) as session, pytest.raises(NotFoundError):
        keys.revoke_key(session, row.prefix)


def test_revoking_by_name_needs_a_unique_live_name(sessions: sessionmaker[Session]) -> None:
    with transaction(sessions) as session:
        keys.create_key(session, "cell", "line-3")
        keys.create_key(session, "cell", "line-3")
    with transaction(sessions) as session, pytest.raises(ConflictError, match="give the prefix"):
        keys.revoke_key(session, "line-3")


def test_unknown_roles_and_empty_names_are_refused(sessions: sessionmaker[Session]) -> None:
    with transaction(sessions) as session:
        with pytest.raises(InvalidInputError, match="unknown role"):
            keys.create_key(session, "root", "x")
        with pytest.raises(InvalidInputError, match="needs a name"):
            keys.create_key(session, "cell", "   ")


def test_roles_admit_admins_everywhere_and_others_only_where_listed() -> None:
    admin, cell = keys.Caller(1, "a", "admin"), keys.Caller(2, "c", "cell")
    assert keys.require_role(admin, "cell") is admin
    assert keys.require_role(cell, "cell", "reviewer") is cell
    with pytest.raises(PermissionDeniedError, match="role cell"):
        keys.require_role(cell, "admin")


def test_has_admin_ignores_revoked_admins(sessions: sessionmaker[Session]) -> None:
    with transaction(sessions) as session:
        assert not keys.has_admin(session)
        row, _ = keys.create_key(session, "admin", "root")
        assert keys.has_admin(session)
        keys.revoke_key(session, row.prefix)
        assert not keys.has_admin(session)


def test_every_key_is_listed_oldest_first_revoked_ones_too(
    sessions: sessionmaker[Session],
) -> None:
    with transaction(sessions) as session:
        assert keys.list_keys(session) == []
        for role, name in (("admin", "root"), ("cell", "cell-1"), ("reviewer", "ana")):
            keys.create_key(session, role, name)
        keys.revoke_key(session, "cell-1")
    with sessions() as session:
        listed = keys.list_keys(session)
    assert [(row.name, row.role) for row in listed] == [
        ("root", "admin"),
        ("cell-1", "cell"),
        ("ana", "reviewer"),
    ]
    assert [row.revoked_at is not None for row in listed] == [False, True, False]
