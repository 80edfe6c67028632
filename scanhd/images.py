"""Decoding pre-scan photos safely, in their own mode and orientation.

Every photo enters through :func:`decode_image`, so the CLI, the training data reader and the
HTTP service refuse the same things for the same reasons and read the same pixels.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path
from typing import NamedTuple, cast

from PIL import ExifTags, Image, ImageOps, UnidentifiedImageError

from scanhd.errors import ImageError

ACCEPTED_FORMATS = ("JPEG", "PNG", "BMP", "TIFF")
DEFAULT_MAX_BYTES = 10 * 1024 * 1024
DEFAULT_MAX_PIXELS = 40_000_000
# EXIF orientations that swap width and height (the transpositions and quarter turns).
SIDEWAYS_ORIENTATIONS = (5, 6, 7, 8)


class ImageHeader(NamedTuple):
    """What the header of encoded photo bytes says: container format and size as encoded."""

    format: str
    width: int
    height: int


def decode_image(
    data: bytes,
    *,
    name: str = "image",
    max_bytes: int = DEFAULT_MAX_BYTES,
    max_pixels: int = DEFAULT_MAX_PIXELS,
    min_size: tuple[int, int] | None = None,
) -> Image.Image:
    """Decode an encoded photo into an upright 8-bit RGB image.

    The format is read from the bytes, never from a file name. The pixel count is checked from
    the header before any pixel is decoded, so a decompression bomb costs nothing. The EXIF
    orientation is applied. Palette, grey, alpha, CMYK and other 8-bit modes are converted to
    RGB; 16-bit and 32-bit integer and float samples are scaled to 8 bits (see
    :func:`_8_bit_scale`), never clipped.

    ``min_size`` is the smallest upright ``(width, height)`` the caller needs (an encoder's
    ``decode_size``): a larger photo is reduced while it is decoded, by the largest integer
    factor that keeps both sides at least that large, so a 40 MP photo never exists at full
    size. JPEG is scaled inside its decoder (:meth:`PIL.Image.Image.draft`, by 1/2, 1/4 or 1/8),
    the rest, and what the decoder leaves, by :meth:`PIL.Image.Image.reduce` (a box average).
    ``None`` decodes at full size.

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
            return _decode(image, min_size)
        except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as exc:
            raise ImageError(
                "corrupt", f"{name}: the image data does not decode ({exc})", source=str(name)
            ) from exc


def _decode(image: Image.Image, min_size: tuple[int, int] | None) -> Image.Image:
    """An opened, checked photo -> upright RGB, reduced to no less than ``min_size``."""
    if min_size is not None and image.format == "JPEG":
        # A JPEG's EXIF is in its header, so the orientation is known before decoding.
        sideways = image.getexif().get(ExifTags.Base.Orientation) in SIDEWAYS_ORIENTATIONS
        image.draft(None, min_size[::-1] if sideways else min_size)
    image.load()
    ImageOps.exif_transpose(image, in_place=True)
    # Reduce in a mode Image.reduce averages correctly: palette indices and 1-bit pixels cannot
    # be averaged, and 16-bit samples have no reduction of their own.
    if image.mode.startswith("I;16"):
        image = image.convert("I")
    elif image.mode not in ("RGB", "L", "I", "F"):
        image = image.convert("RGB")
    # The scale to 8 bits comes from the whole photo: averaging lowers its maximum, which would
    # otherwise read as fewer bits and brighten the photo.
    scale = _8_bit_scale(image) if image.mode in ("I", "F") else None
    if min_size is not None:
        factor = min(image.width // min_size[0], image.height // min_size[1])
        if factor > 1:
            image = image.reduce(factor)
    if scale is not None:
        offset, to_8_bit = scale
        # Converting to L truncates; the half rounds, as averaging 8-bit pixels does.
        image = image.convert("F").point(lambda value: (value - offset) * to_8_bit + 0.5)
        image = image.convert("L")
    return image if image.mode == "RGB" else image.convert("RGB")


def _8_bit_scale(image: Image.Image) -> tuple[float, float]:
    """``(offset, factor)`` taking a 32-bit integer or float image to 8 bits: by its bit depth
    or its real range.

    Non-negative integers are divided by the full scale of the fewest bits (8 or more) that
    hold their maximum, so a 16-bit ramp keeps its ramp, a 12-bit sensor's white is 255 and
    ratios between pixels (what the photometric descriptor reads) are kept. Floats within
    [0, 1] are taken as that range. Anything else (negative values, floats beyond 1) is
    stretched from its minimum to its maximum.
    """
    # One band, so the extrema are two numbers.
    low, high = (float(value) for value in cast(tuple[float, float], image.getextrema()))
    if image.mode == "I" and low >= 0:
        offset, full_scale = 0.0, float((1 << max(8, int(high).bit_length())) - 1)
    elif image.mode == "F" and low >= 0 and high <= 1:
        offset, full_scale = 0.0, 1.0
    else:
        offset, full_scale = low, high - low or 1.0
    return offset, 255.0 / full_scale


def read_image(
    path: str | Path,
    *,
    max_bytes: int = DEFAULT_MAX_BYTES,
    max_pixels: int = DEFAULT_MAX_PIXELS,
    min_size: tuple[int, int] | None = None,
) -> Image.Image:
    """Read and decode a photo file (see :func:`decode_image`); errors name the path."""
    return decode_image(
        read_image_bytes(path),
        name=str(path),
        max_bytes=max_bytes,
        max_pixels=max_pixels,
        min_size=min_size,
    )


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


def image_header(data: bytes) -> ImageHeader:
    """The header of encoded photo bytes already accepted by :func:`decode_image`."""
    with Image.open(io.BytesIO(data)) as image:
        return ImageHeader(str(image.format), image.width, image.height)
