"""Errors of the flywheel's storage and services; they carry no HTTP status (see app.errors)."""

from __future__ import annotations

from scanhd.errors import ScanHDError


class FlywheelError(ScanHDError):
    """Base class of every error the flywheel raises on purpose."""


class NotFoundError(FlywheelError):
    """A record that does not exist (or is not visible to the caller)."""

    def __init__(self, kind: str, identifier: object) -> None:
        super().__init__(f"{kind} {identifier!s} does not exist")
        self.kind = kind
        self.identifier = identifier


class PhotoMissingError(FlywheelError):
    """A photo the store has a row for but not its bytes (a file or rows deleted by hand)."""

    def __init__(self, sha256: str, sample_id: str | None = None) -> None:
        owner = f"the photo of sample {sample_id}" if sample_id is not None else "the photo"
        super().__init__(f"{owner} ({sha256}) is missing from the photo store")
        self.sha256 = sha256
        self.sample_id = sample_id
        self.field = None if sample_id is None else "sample_id"


class PhotoChecksumError(FlywheelError):
    """Stored photo bytes whose sha256 is not the one the photo is stored under."""


class InvalidInputError(FlywheelError):
    """A value the flywheel refuses (an empty name, an unknown role), and the field it was in."""

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class ConflictError(FlywheelError):
    """The request is valid but clashes with the current state (a lease, a running job)."""


class AuthenticationError(FlywheelError):
    """No API key, or one that is unknown or revoked."""


class PermissionDeniedError(FlywheelError):
    """A valid API key whose role may not do this."""


class DatabaseNotReadyError(FlywheelError):
    """The database cannot be reached or its schema is not the one this code expects."""


class ModelUnavailableError(FlywheelError):
    """No model version is active, or a version cannot be loaded."""


class StorageFullError(FlywheelError):
    """The photo disk has no room (out of space or over quota); nothing of the photo was kept."""
