"""Domain errors of the ML core.

They carry no transport detail: the CLI turns them into a message and an exit code, the HTTP
layer maps them to status codes in one place.
"""

from __future__ import annotations


class ScanHDError(Exception):
    """Base class of every error the core raises on purpose."""

    code = "scanhd_error"


class ProfileError(ScanHDError):
    """A sensor profile file is malformed; names the file and the field."""

    code = "invalid_profile"

    def __init__(self, source: str, field: str, message: str) -> None:
        super().__init__(f"{source}: field '{field}': {message}")
        self.source = source
        self.field = field
        self.reason = message


class InvalidConfigurationError(ScanHDError):
    """A parameter configuration is not valid under the sensor profile."""

    code = "invalid_parameters"

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


class ImageError(ScanHDError):
    """A photo could not be accepted.

    ``reason`` is one of ``empty``, ``too_large``, ``too_many_pixels``, ``unsupported_format``,
    ``corrupt``, ``missing``, ``unreadable``.
    """

    code = "invalid_image"

    def __init__(self, reason: str, message: str, source: str | None = None) -> None:
        super().__init__(message)
        self.reason = reason
        self.source = source
        """The file or upload the photo came from, when known."""


class InstructionError(ScanHDError):
    """An instruction is empty, too long or has no letter in it."""

    code = "invalid_instruction"
    field = "instruction"


class DatasetError(ScanHDError):
    """A dataset directory or one of its manifest lines is unusable."""

    code = "invalid_dataset"

    def __init__(
        self, source: str, message: str, line: int | None = None, field: str | None = None
    ) -> None:
        where = source if line is None else f"{source}, line {line}"
        what = message if field is None else f"field '{field}': {message}"
        super().__init__(f"{where}: {what}")
        self.source = source
        self.line = line
        self.field = field


class NotFittedError(ScanHDError):
    """A model was asked to predict before it was trained."""

    code = "not_fitted"


class ArtifactError(ScanHDError):
    """A saved model artifact is missing, corrupt or incompatible."""

    code = "invalid_artifact"


class EncoderMismatchError(ArtifactError):
    """A model was loaded with an encoder other than the one it was trained with."""

    code = "encoder_mismatch"


class EncoderUnavailableError(ScanHDError):
    """An encoder's weights or package are not available on this machine."""

    code = "encoder_unavailable"


class MissingExtraError(ScanHDError):
    """A command needs an optional extra of the package (``pip install 'scanhd[eval]'``) that is
    not installed."""

    code = "missing_extra"

    def __init__(self, command: str, extra: str, module: str) -> None:
        super().__init__(
            f"{command} needs the {extra} extra ({module} is not installed): "
            f"pip install 'scanhd[{extra}]'"
        )
        self.extra = extra
        self.module = module
