"""Signed, expiring photo links: a browser that cannot send an API key may load one photo.

A link carries its expiry (unix seconds) and an HMAC-SHA256, keyed by the service's secret,
over the sample id and that expiry; nothing in it works as a key for anything else.
"""

from __future__ import annotations

import hashlib
import hmac
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy.orm import Session

from flywheel.errors import PermissionDeniedError
from flywheel.store.models import utc_now
from flywheel.store.service_secrets import shared_secret

SECRET_NAME = "photo_links"


@dataclass(frozen=True, repr=False)
class PhotoSigner:
    secret: bytes

    @classmethod
    def for_service(cls, session: Session, configured: str | None) -> PhotoSigner:
        """The configured secret, else the one the database keeps for every replica."""
        if configured:
            return cls(configured.encode())
        return cls(shared_secret(session, SECRET_NAME))

    def signature(self, sample_id: str, expires: int) -> str:
        message = f"{sample_id}\n{expires}".encode()
        return hmac.new(self.secret, message, hashlib.sha256).hexdigest()

    def query(self, sample_id: str, lifetime: timedelta, now: datetime | None = None) -> str:
        """The query string that lets the photo of ``sample_id`` load for ``lifetime``."""
        expires = int(((now or utc_now()) + lifetime).timestamp())
        return f"expires={expires}&signature={self.signature(sample_id, expires)}"

    def verify(
        self, sample_id: str, expires: int, signature: str, now: datetime | None = None
    ) -> None:
        """Nothing when the link is genuine and current, else :class:`PermissionDeniedError`
        (whose message holds nothing of the link)."""
        expected = self.signature(sample_id, expires)
        genuine = hmac.compare_digest(signature.encode(), expected.encode())
        if not genuine:
            raise PermissionDeniedError("the photo link is not valid; export the tasks again")
        if expires <= (now or utc_now()).timestamp():
            raise PermissionDeniedError("the photo link has expired; export the tasks again")
