"""Sign-in for the review page: the reviewer's API key in an HttpOnly, SameSite=Strict cookie.

Every page request authenticates the cookie with the same key functions as the ``X-API-Key``
header, so a revoked key ends its page sessions at once. The key is never logged or echoed.
"""

from __future__ import annotations

from fastapi import Request
from fastapi.responses import Response
from sqlalchemy.orm import Session

from app.deps import SessionDep
from flywheel.errors import AuthenticationError, PermissionDeniedError
from flywheel.store.keys import Caller, authenticate, require_role

COOKIE = "scanhd_review_key"
COOKIE_PATH = "/review"
PAGE_ROLES = ("reviewer",)  # admins are admitted too


class SignInRequired(Exception):  # noqa: N818 (a redirect, not an error)
    """The request carries no cookie, or one whose key is no longer valid for the page."""


def sign_in(session: Session, plain_key: str) -> Caller:
    """The caller behind a key pasted into the sign-in form (AuthenticationError if none)."""
    return require_role(authenticate(session, plain_key.strip()), *PAGE_ROLES)


def page_caller(request: Request, session: SessionDep) -> Caller:
    """The signed-in reviewer, or :class:`SignInRequired`."""
    try:
        caller = sign_in(session, request.cookies.get(COOKIE, ""))
    except (AuthenticationError, PermissionDeniedError) as exc:
        raise SignInRequired from exc
    request.state.caller = caller.name
    return caller


def keep_key(response: Response, request: Request, plain_key: str) -> None:
    response.set_cookie(
        COOKIE,
        plain_key.strip(),
        path=COOKIE_PATH,
        httponly=True,
        samesite="strict",
        secure=request.url.scheme == "https",
    )


def forget_key(response: Response) -> None:
    response.delete_cookie(COOKIE, path=COOKIE_PATH, httponly=True, samesite="strict")
