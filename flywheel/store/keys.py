"""API keys: ``shd_<prefix>_<secret>``, of which only the prefix and a sha256 of the whole are kept.

Keys are 160 random bits, so a plain sha256 (not a slow password hash) already makes a stolen
table useless, and lookup by prefix keeps verification a single indexed read.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.orm import Session

from flywheel.errors import (
    AuthenticationError,
    ConflictError,
    InvalidInputError,
    NotFoundError,
    PermissionDeniedError,
)
from flywheel.store.models import ApiKey, utc_now

ROLES = ("cell", "reviewer", "admin")
KEY_PREFIX = "shd"


@dataclass(frozen=True)
class Caller:
    """Who is calling: the verified key's id, name and role."""

    key_id: int
    name: str
    role: str


def create_key(session: Session, role: str, name: str) -> tuple[ApiKey, str]:
    """Add a key; returns its row and the plain key, which is shown once and never stored."""
    if role not in ROLES:
        raise InvalidInputError(f"unknown role {role!r}; choose one of {', '.join(ROLES)}")
    if not name.strip():
        raise InvalidInputError("a key needs a name")
    prefix = secrets.token_hex(6)
    plain = f"{KEY_PREFIX}_{prefix}_{secrets.token_urlsafe(20)}"
    row = ApiKey(name=name.strip(), role=role, prefix=prefix, secret_sha256=_digest(plain))
    session.add(row)
    session.flush()
    return row, plain


def revoke_key(session: Session, prefix_or_name: str) -> ApiKey:
    """Revoke the key with this prefix (or, when unique, this name)."""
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
    if not hmac.compare_digest(row.secret_sha256, _digest(plain)):
        raise AuthenticationError("the API key is not valid")
    return Caller(row.id, row.name, row.role)


def require_role(caller: Caller, *roles: str) -> Caller:
    """Admins may do everything; others only what their role allows."""
    if caller.role != "admin" and caller.role not in roles:
        raise PermissionDeniedError(
            f"key {caller.name!r} has role {caller.role}; this needs role {' or '.join(roles)}"
        )
    return caller


def has_admin(session: Session) -> bool:
    row = session.scalar(
        select(ApiKey.id).where(ApiKey.role == "admin", ApiKey.revoked_at.is_(None)).limit(1)
    )
    return row is not None


def _digest(plain: str) -> str:
    return hashlib.sha256(plain.encode()).hexdigest()
