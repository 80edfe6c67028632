import io
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import ExifTags, Image

from scanhd.encoders.lite import LiteEncoder
from scanhd.errors import ImageError
from scanhd.images import decode_image, read_image
from tests.photos import encoded


@pytest.mark.parametrize("fmt", ["JPEG", "PNG", "BMP", "TIFF"])
def test_accepted_formats_decode_to_rgb(fmt: str) -> None:
    image = decode_image(encoded(fmt))
    assert image.mode == "RGB"
    assert image.size == (64, 48)


def test_greyscale_is_converted_not_refused() -> None:
    assert decode_image(encoded("PNG", mode="L")).mode == "RGB"


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"", "empty"),
        (b"this is not an image at all", "unsupported_format"),
        (encoded("GIF"), "unsupported_format"),
        (encoded("JPEG")[:200], "corrupt"),
    ],
)
def test_bad_photos_are_refused_with_a_reason(data: bytes, reason: str) -> None:
    with pytest.raises(ImageError) as caught:
        decode_image(data, name="photo.jpg")
    assert caught.value.reason == reason
    assert "photo.jpg" in str(caught.value)


def test_size_and_pixel_limits() -> None:
    data = encoded("PNG", size=(100, 100))
    with pytest.raises(ImageError) as caught:
        decode_image(data, max_bytes=len(data) - 1)
    assert caught.value.reason == "too_large"
    with pytest.raises(ImageError) as caught:
        decode_image(data, max_pixels=9_999)
    assert caught.value.reason == "too_many_pixels"
    assert decode_image(data, max_pixels=10_000).size == (100, 100)


def test_read_image_names_missing_files(tmp_path: Path) -> None:
    with pytest.raises(ImageError, match="no such file") as caught:
        read_image(tmp_path / "absent.png")
    assert caught.value.reason == "missing"


def scene(size: tuple[int, int] = (96, 64)) -> Image.Image:
    """A photo-like RGB image that no flip or turn leaves unchanged: gradients and a corner."""
    width, height = size
    columns = np.linspace(0, 255, width)[None, :].repeat(height, axis=0)
    rows = np.linspace(0, 255, height)[:, None].repeat(width, axis=1)
    pixels = np.stack([columns, rows, 255 - (columns + rows) / 2], axis=2).astype(np.uint8)
    pixels[: height // 4, : width // 4] = (250, 250, 250)
    return Image.fromarray(pixels, "RGB")


def saved(image: Image.Image, fmt: str, **options: Any) -> bytes:
    buffer = io.BytesIO()
    image.save(buffer, format=fmt, **options)
    return buffer.getvalue()


def pixels(image: Image.Image) -> np.ndarray:
    return np.asarray(image, dtype=np.int16)


@pytest.mark.parametrize(
    ("mode", "fmt", "samples"),
    [
        ("I;16", "PNG", np.arange(256) * 257),  # 16-bit, full range
        ("I;16", "PNG", np.round(np.arange(256) * 4095 / 255)),  # a 12-bit sensor in 16 bits
        ("I", "TIFF", np.arange(256) * 2**23),  # 32-bit integers
        ("F", "TIFF", np.arange(256) / 255),  # floats in [0, 1]
        ("F", "TIFF", np.arange(256) * 4.0 - 20.0),  # floats beyond it: their own range
    ],
)
def test_high_bit_depth_ramps_keep_their_ramp(mode: str, fmt: str, samples: np.ndarray) -> None:
    dtype = {"I;16": np.uint16, "I": np.int32, "F": np.float32}[mode]
    ramp = np.tile(samples.astype(dtype), (8, 1))
    source = Image.fromarray(ramp)
    assert source.mode == mode
    image = decode_image(saved(source, fmt))
    assert image.mode == "RGB"
    grey = pixels(image)[:, :, 0]
    assert (pixels(image) == grey[:, :, None]).all()
    assert np.abs(grey - np.arange(256)).max() <= 1


def test_a_16_bit_photo_reduced_while_decoded_reads_as_its_8_bit_twin() -> None:
    # One bright pixel uses the top bit; no average of four by four pixels reaches it.
    grey = np.asarray(scene((640, 480)).convert("L")) // 3
    grey[200, 300] = 200
    assert grey.reshape(120, 4, 160, 4).mean(axis=(1, 3)).max() < 128
    sixteen_bit = saved(Image.fromarray(grey.astype(np.uint16) * 257), "PNG")
    twin = saved(Image.fromarray(grey.astype(np.uint8)), "PNG")
    image = decode_image(sixteen_bit, min_size=(160, 120))
    assert image.size == (160, 120)
    assert (pixels(image) == pixels(decode_image(twin, min_size=(160, 120)))).all()


@pytest.mark.parametrize("orientation", [2, 3, 4, 5, 6, 7, 8])
def test_a_photo_with_an_exif_orientation_is_read_upright(orientation: int) -> None:
    upright = scene()
    # The camera stored the frame so that this transposition makes it upright.
    turn = {
        2: Image.Transpose.FLIP_LEFT_RIGHT,
        3: Image.Transpose.ROTATE_180,
        4: Image.Transpose.FLIP_TOP_BOTTOM,
        5: Image.Transpose.TRANSPOSE,
        6: Image.Transpose.ROTATE_270,
        7: Image.Transpose.TRANSVERSE,
        8: Image.Transpose.ROTATE_90,
    }[orientation]
    inverse = {
        Image.Transpose.ROTATE_270: Image.Transpose.ROTATE_90,
        Image.Transpose.ROTATE_90: Image.Transpose.ROTATE_270,
    }.get(turn, turn)
    exif = Image.Exif()
    exif[ExifTags.Base.Orientation] = orientation
    stored = saved(upright.transpose(inverse), "PNG", exif=exif)
    assert (pixels(decode_image(stored)) == pixels(upright)).all()


@pytest.mark.parametrize("orientation", [6, 8])
def test_a_turned_jpeg_is_read_upright_also_when_reduced(orientation: int) -> None:
    upright = scene((640, 480))
    stored_turn = Image.Transpose.ROTATE_90 if orientation == 6 else Image.Transpose.ROTATE_270
    exif = Image.Exif()
    exif[ExifTags.Base.Orientation] = orientation
    turned = saved(upright.transpose(stored_turn), "JPEG", quality=95, exif=exif)
    reference = saved(upright, "JPEG", quality=95)
    for min_size in (None, (160, 120)):
        image = decode_image(turned, min_size=min_size)
        expected = decode_image(reference, min_size=min_size)
        assert image.size == expected.size == (min_size or (640, 480))
        assert np.abs(pixels(image) - pixels(expected)).mean() < 2


@pytest.mark.parametrize(
    ("mode", "fmt", "tolerance"),
    [
        ("P", "PNG", 0),
        ("1", "PNG", 0),
        ("L", "PNG", 0),
        ("LA", "PNG", 0),
        ("RGBA", "PNG", 0),
        ("CMYK", "TIFF", 0),
        ("CMYK", "JPEG", 3),
        ("L", "JPEG", 3),
    ],
)
def test_every_mode_is_read_and_reduced_in_colour(mode: str, fmt: str, tolerance: float) -> None:
    source = scene((256, 192)).convert(mode)
    data = saved(source, fmt, **({"quality": 95} if fmt == "JPEG" else {}))
    image = decode_image(data, min_size=(64, 48))
    assert (image.mode, image.size) == ("RGB", (64, 48))
    expected = Image.open(io.BytesIO(data)).convert("RGB").reduce(4)
    assert np.abs(pixels(image) - pixels(expected)).mean() <= tolerance


@pytest.mark.parametrize(("fmt", "tolerance"), [("PNG", 0), ("JPEG", 2)])
def test_a_large_photo_is_decoded_reduced_to_what_is_needed(fmt: str, tolerance: float) -> None:
    data = saved(scene((2560, 1920)), fmt)
    image = decode_image(data, min_size=(640, 480))
    assert image.size == (640, 480)
    full = decode_image(data)
    assert full.size == (2560, 1920)
    assert np.abs(pixels(image) - pixels(full.reduce(4))).mean() <= tolerance
    # Never below what was asked for, and less than twice it on the side that sets the factor.
    width, height = decode_image(data, min_size=(700, 480)).size
    assert width >= 700 and height >= 480 and min(width / 700, height / 480) < 2


def test_photos_of_the_training_size_decode_at_the_photometric_grid() -> None:
    data = saved(scene((640, 480)), "JPEG")
    image = decode_image(data, min_size=LiteEncoder().decode_size)
    assert image.size == (160, 120)
    assert np.abs(pixels(image) - pixels(decode_image(data).reduce(4))).mean() <= 2
