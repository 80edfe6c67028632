"""Decoding pre-scan photos safely.

Every photo enters through :func:`decode_image`, so the CLI, the training data reader and the
HTTP service refuse the same things for the same reasons.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

from PIL import Image, UnidentifiedImageError

from scanhd.errors import ImageError

ACCEPTED_FORMATS = ("JPEG", "PNG", "BMP", "TIFF")
DEFAULT_MAX_BYTES = 10 * 1024 * 1024
DEFAULT_MAX_PIXELS = 40_000_000


def decode_image(
    data: bytes,
    *,
    name: str = "image",
    max_bytes: int = DEFAULT_MAX_BYTES,
    max_pixels: int = DEFAULT_MAX_PIXELS,
) -> Image.Image:
    """Decode an encoded photo into an RGB image.

    The format is read from the bytes, never from a file name. The pixel count is checked from
    the header before any pixel is decoded, so a decompression bomb costs nothing.

    Raises :class:`ImageError` with reason ``empty``, ``too_large``, ``unsupported_format``,
    ``too_many_pixels`` or ``corrupt``; ``name`` is used in the message.
    """
    if not data:
        raise ImageError("empty", f"{name}: the file is empty", source=name)
    if len(data) > max_bytes:
        raise ImageError(
            "too_large",
            f"{name}: {len(data)} bytes is more than the limit of {max_bytes} bytes",
            source=name,
        )
    with warnings.catch_warnings():
        # Pillow warns on large images; the explicit pixel limit below is the real guard.
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        try:
            image = Image.open(io.BytesIO(data), formats=None)
        except UnidentifiedImageError as exc:
            raise ImageError(
                "unsupported_format",
                f"{name}: not a recognised image; accepted formats: {', '.join(ACCEPTED_FORMATS)}",
                source=name,
            ) from exc
        except (OSError, ValueError, Image.DecompressionBombError) as exc:
            raise ImageError(
                "corrupt", f"{name}: the image header cannot be read ({exc})", source=str(name)
            ) from exc
        if image.format not in ACCEPTED_FORMATS:
            raise ImageError(
                "unsupported_format",
                f"{name}: format {image.format} is not accepted; "
                f"accepted formats: {', '.join(ACCEPTED_FORMATS)}",
                source=name,
            )
        width, height = image.size
        if width * height > max_pixels:
            raise ImageError(
                "too_many_pixels",
                f"{name}: {width}x{height} is {width * height} pixels, "
                f"more than the limit of {max_pixels}",
                source=name,
            )
        if width == 0 or height == 0:
            raise ImageError("corrupt", f"{name}: the image has no pixels", source=name)
        try:
            image.load()
            return image.convert("RGB")
        except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as exc:
            raise ImageError(
                "corrupt", f"{name}: the image data does not decode ({exc})", source=str(name)
            ) from exc


def read_image(path: str | Path, **limits: int) -> Image.Image:
    """Read and decode a photo file; errors name the path."""
    return decode_image(read_image_bytes(path), name=str(path), **limits)


def read_image_bytes(path: str | Path) -> bytes:
    """A photo file's bytes; a missing or unreadable file raises :class:`ImageError`."""
    path = Path(path)
    try:
        return path.read_bytes()
    except FileNotFoundError as exc:
        raise ImageError("missing", f"{path}: no such file", source=str(path)) from exc
    except OSError as exc:
        raise ImageError(
            "unreadable", f"{path}: cannot be read ({exc.strerror})", source=str(path)
        ) from exc


def image_format(data: bytes) -> str:
    """The container format of encoded photo bytes already accepted by :func:`decode_image`."""
    with Image.open(io.BytesIO(data)) as image:
        return str(image.format)
