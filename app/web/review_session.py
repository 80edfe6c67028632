"""Sign-in for the review page: a server-side session whose random token is the cookie.

The API key is checked once, at sign-in, and is never stored in the cookie (HttpOnly,
SameSite=Strict, Secure over https), logged or echoed. Every page request looks its session up
in the database, so signing out, the session's expiry or a revoked key end it at once.
"""

from __future__ import annotations

from datetime import timedelta

from fastapi import Request
from fastapi.responses import Response
from sqlalchemy.orm import Session

from app.deps import SessionDep
from flywheel.errors import AuthenticationError, PermissionDeniedError
from flywheel.store.keys import Caller, authenticate, require_role
from flywheel.store.review_sessions import close_session, open_session, session_caller
from flywheel.store.vocabulary import Role

COOKIE = "scanhd_review_session"
COOKIE_PATH = "/review"
PAGE_ROLES = (Role.REVIEWER,)  # admins are admitted too


class SignInRequired(Exception):  # noqa: N818 (a redirect, not an error)
    """The request carries no cookie, or one whose session has ended."""


def sign_in(session: Session, plain_key: str) -> Caller:
    """The caller behind a key pasted into the sign-in form (AuthenticationError if none)."""
    return require_role(authenticate(session, plain_key.strip()), *PAGE_ROLES)


def page_caller(request: Request, session: SessionDep) -> Caller:
    """The signed-in reviewer, or :class:`SignInRequired`."""
    try:
        caller = require_role(session_caller(session, request.cookies.get(COOKIE)), *PAGE_ROLES)
    except (AuthenticationError, PermissionDeniedError) as exc:
        raise SignInRequired from exc
    request.state.caller = caller.name
    return caller


def start_session(session: Session, request: Request, caller: Caller, lifetime: timedelta) -> str:
    """A new session for ``caller``, replacing the one this browser had; returns its token."""
    close_session(session, request.cookies.get(COOKIE))
    return open_session(session, caller, lifetime)


def end_session(session: Session, request: Request) -> None:
    close_session(session, request.cookies.get(COOKIE))


def keep_session(response: Response, request: Request, token: str, lifetime: timedelta) -> None:
    response.set_cookie(
        COOKIE,
        token,
        max_age=int(lifetime.total_seconds()),
        path=COOKIE_PATH,
        httponly=True,
        samesite="strict",
        secure=request.url.scheme == "https",
    )


def forget_session(response: Response) -> None:
    response.delete_cookie(COOKIE, path=COOKIE_PATH, httponly=True, samesite="strict")
