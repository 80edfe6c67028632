"""API keys: ``shd_<prefix>_<secret>``, of which only the prefix and a sha256 of the whole are kept.

Keys are 160 random bits, so a plain sha256 (not a slow password hash) already makes a stolen
table useless, and lookup by prefix keeps verification a single indexed read.

A cell key sees only the recommendations it asked for unless it was created with
``sees_all_cells`` (a line controller or a dashboard over several cells); reviewers and admins
see all.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from dataclasses import dataclass

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from flywheel.errors import (
    AuthenticationError,
    ConflictError,
    InvalidInputError,
    NotFoundError,
    PermissionDeniedError,
)
from flywheel.store.models import ApiKey, ReviewSession, utc_now
from flywheel.store.vocabulary import Role

KEY_PREFIX = "shd"


@dataclass(frozen=True)
class Caller:
    """Who is calling: the verified key's id, name, role and grant."""

    key_id: int
    name: str
    role: Role
    sees_all_cells: bool = False

    @property
    def recommendations_of(self) -> int | None:
        """The key whose recommendations this caller may see, or None for every key's."""
        if self.role == Role.CELL and not self.sees_all_cells:
            return self.key_id
        return None


def caller_of(row: ApiKey) -> Caller:
    return Caller(row.id, row.name, row.role, row.sees_all_cells)


def create_key(
    session: Session, role: Role, name: str, *, sees_all_cells: bool = False
) -> tuple[ApiKey, str]:
    """Add a key; returns its row and the plain key, which is shown once and never stored."""
    if role not in set(Role):
        raise InvalidInputError(f"unknown role {role!r}; choose one of {', '.join(Role)}")
    if not name.strip():
        raise InvalidInputError("a key needs a name")
    if sees_all_cells and role != Role.CELL:
        raise InvalidInputError(f"only cell keys take a grant; a {role} key sees every cell")
    prefix = secrets.token_hex(6)
    plain = f"{KEY_PREFIX}_{prefix}_{secrets.token_urlsafe(20)}"
    row = ApiKey(
        name=name.strip(),
        role=role,
        prefix=prefix,
        secret_sha256=sha256_hex(plain),
        sees_all_cells=sees_all_cells,
    )
    session.add(row)
    session.flush()
    return row, plain


def revoke_key(session: Session, prefix_or_name: str) -> ApiKey:
    """Revoke the key with this prefix (or, when unique, this name), ending its page sessions."""
    rows = session.scalars(
        select(ApiKey).where((ApiKey.prefix == prefix_or_name) | (ApiKey.name == prefix_or_name))
    ).all()
    live = [row for row in rows if row.revoked_at is None]
    if not live:
        raise NotFoundError("active key", prefix_or_name)
    if len(live) > 1:
        raise ConflictError(
            f"{len(live)} active keys are named {prefix_or_name!r}; give the prefix"
        )
    live[0].revoked_at = utc_now()
    session.execute(delete(ReviewSession).where(ReviewSession.api_key_id == live[0].id))
    return live[0]


def authenticate(session: Session, plain: str | None) -> Caller:
    """The caller behind a plain key; unknown, malformed or revoked keys are refused alike."""
    if not plain:
        raise AuthenticationError("an API key is required in the X-API-Key header")
    parts = plain.split("_", 2)  # the secret is URL-safe base64, which may hold "_"
    if len(parts) != 3 or parts[0] != KEY_PREFIX:
        raise AuthenticationError("the API key is not valid")
    row = session.scalar(select(ApiKey).where(ApiKey.prefix == parts[1]))
    if row is None or row.revoked_at is not None:
        raise AuthenticationError("the API key is not valid")
    if not hmac.compare_digest(row.secret_sha256, sha256_hex(plain)):
        raise AuthenticationError("the API key is not valid")
    return caller_of(row)


def require_role(caller: Caller, *roles: Role) -> Caller:
    """Admins may do everything; others only what their role allows."""
    if caller.role != Role.ADMIN and caller.role not in roles:
        raise PermissionDeniedError(
            f"key {caller.name!r} has role {caller.role}; this needs role {' or '.join(roles)}"
        )
    return caller


def list_keys(session: Session) -> list[ApiKey]:
    """Every key ever created, revoked ones too, oldest first."""
    return list(session.scalars(select(ApiKey).order_by(ApiKey.id)))


def has_admin(session: Session) -> bool:
    row = session.scalar(
        select(ApiKey.id).where(ApiKey.role == Role.ADMIN, ApiKey.revoked_at.is_(None)).limit(1)
    )
    return row is not None


def sha256_hex(plain: str) -> str:
    return hashlib.sha256(plain.encode()).hexdigest()
