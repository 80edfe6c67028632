from pathlib import Path

import pytest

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
