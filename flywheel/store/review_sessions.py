"""Review-page sessions: a random token in the reviewer's cookie stands for their API key.

Only the token's sha256 is stored, so neither the cookie nor the table holds anything that
works as a key. A session ends at sign-out, at its expiry, or when its key is revoked
(:func:`flywheel.store.keys.revoke_key` deletes the key's sessions; the lookup checks the key
as well).
"""

from __future__ import annotations

import secrets
from datetime import timedelta

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from flywheel.errors import AuthenticationError
from flywheel.store.keys import Caller, caller_of, sha256_hex
from flywheel.store.models import ApiKey, ReviewSession, utc_now

TOKEN_BYTES = 32


def open_session(session: Session, caller: Caller, lifetime: timedelta) -> str:
    """Start a session for ``caller``; returns the token for the cookie (stored only hashed)."""
    now = utc_now()
    session.execute(delete(ReviewSession).where(ReviewSession.expires_at <= now))
    token = secrets.token_urlsafe(TOKEN_BYTES)
    session.add(
        ReviewSession(
            token_sha256=sha256_hex(token),
            api_key_id=caller.key_id,
            created_at=now,
            expires_at=now + lifetime,
        )
    )
    session.flush()
    return token


def session_caller(session: Session, token: str | None) -> Caller:
    """The caller of a live session; AuthenticationError when none, expired or revoked."""
    if not token:
        raise AuthenticationError("not signed in")
    key = session.scalar(
        select(ApiKey)
        .join(ReviewSession, ReviewSession.api_key_id == ApiKey.id)
        .where(
            ReviewSession.token_sha256 == sha256_hex(token),
            ReviewSession.expires_at > utc_now(),
            ApiKey.revoked_at.is_(None),
        )
    )
    if key is None:
        raise AuthenticationError("the sign-in has ended; sign in again")
    return caller_of(key)


def close_session(session: Session, token: str | None) -> None:
    """End the session of ``token`` (nothing when there is none)."""
    if token:
        session.execute(
            delete(ReviewSession).where(ReviewSession.token_sha256 == sha256_hex(token))
        )
