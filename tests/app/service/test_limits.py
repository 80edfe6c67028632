import base64
import hashlib
import io
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path

import pytest
from PIL import Image

from flywheel.store.models import Photo, RecommendationRecord
from tests.app.service.conftest import Artifact, Service, register, role_keys, running
from tests.app.service.errors import assert_error
from tests.photos import encoded

MB = 1024 * 1024


def png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def sparse_png(width: int, height: int) -> bytes:
    """A valid greyscale PNG of ``width`` x ``height`` black pixels (tiny once compressed)."""
    rows = zlib.compress(b"\x00" * ((width + 1) * height), 9)
    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + png_chunk(b"IHDR", header)
        + png_chunk(b"IDAT", rows)
        + png_chunk(b"IEND", b"")
    )


def gif() -> bytes:
    buffer = io.BytesIO()
    Image.new("RGB", (32, 32), (10, 200, 30)).save(buffer, format="GIF")
    return buffer.getvalue()


@pytest.fixture
def nothing_stored(service: Service, photo: bytes) -> Iterator[None]:
    """After the test's bad requests: no recommendation row, no photo row or file."""
    yield
    assert service.count(RecommendationRecord) == 0
    assert service.count(Photo) == 0
    assert service.stored_photos() == []


@pytest.mark.usefixtures("nothing_stored")
def test_a_photo_over_10_mb_is_413(service: Service, photo: bytes) -> None:
    just_over = photo + bytes(10 * MB + 1 - len(photo))
    assert_error(service.recommend(just_over), 413, "image_too_large")
    response = service.client.post(
        "/v1/recommend",
        json={"image_base64": base64.b64encode(just_over).decode(), "instruction": "check it"},
        headers=service.headers("cell"),
    )
    assert_error(response, 413, "image_too_large")
    # A body far over the limit is refused from its Content-Length, before it is read.
    assert_error(service.recommend(photo + bytes(12 * MB)), 413, "request_too_large")


@pytest.mark.usefixtures("nothing_stored")
def test_a_chunked_body_is_cut_off_at_the_limit(service: Service) -> None:
    def chunks() -> Iterator[bytes]:
        for _ in range(12):
            yield bytes(MB)

    response = service.client.post(
        "/v1/recommend",
        content=chunks(),
        headers={**service.headers("cell"), "Content-Type": "multipart/form-data; boundary=x"},
    )
    assert_error(response, 413, "request_too_large")


def test_a_smaller_configured_limit_is_honoured(
    backend: str, tmp_path: Path, model: Artifact, photo: bytes
) -> None:
    register(backend, model, active=model.version)
    limit = len(photo) - 1
    with running(backend, tmp_path, role_keys(backend), max_image_bytes=limit) as service:
        # Just over the photo limit: the body passes, the photo is refused.
        assert_error(service.recommend(photo), 413, "image_too_large")
        # Far over it: refused before the body is read.
        assert_error(service.recommend(photo + bytes(2 * MB)), 413, "request_too_large")
        assert service.count(RecommendationRecord) == 0
        assert service.stored_photos() == []


@pytest.mark.usefixtures("nothing_stored")
def test_more_than_40_megapixels_is_413(service: Service) -> None:
    bomb = sparse_png(8000, 5001)
    assert len(bomb) < 100_000
    error = assert_error(service.recommend(bomb), 413, "image_too_many_pixels")
    assert "40000000" in error["message"]


def test_40_megapixel_check_reads_only_the_header(service: Service) -> None:
    assert Image.open(io.BytesIO(sparse_png(8000, 5001))).size == (8000, 5001)


@pytest.mark.usefixtures("nothing_stored")
@pytest.mark.parametrize(
    "data",
    [gif(), b"%PDF-1.7\n1 0 obj << /Type /Catalog >> endobj\n%%EOF\n", b"check the pads"],
    ids=["gif", "pdf", "text"],
)
def test_anything_but_jpeg_png_bmp_tiff_is_415(service: Service, data: bytes) -> None:
    assert_error(service.recommend(data), 415, "unsupported_image_format")


@pytest.mark.usefixtures("nothing_stored")
def test_a_truncated_jpeg_is_422(service: Service, photo: bytes) -> None:
    assert_error(service.recommend(photo[: len(photo) // 2]), 422, "image_not_decodable")


@pytest.mark.usefixtures("nothing_stored")
def test_an_empty_file_is_422(service: Service) -> None:
    response = service.recommend(b"")
    assert response.status_code == 422


@pytest.mark.usefixtures("nothing_stored")
@pytest.mark.parametrize(
    "instruction",
    ["", "   ", "x" * 1001, "1234 5678 !!", "\t\n"],
    ids=["empty", "blank", "1001", "no-letter", "ws"],
)
def test_bad_instructions_are_422(service: Service, photo: bytes, instruction: str) -> None:
    response = service.recommend(photo, instruction)
    assert response.status_code == 422, response.text
    assert response.json()["error"]["field"] == "instruction"
    as_json = service.client.post(
        "/v1/recommend",
        json={"image_base64": base64.b64encode(photo).decode(), "instruction": instruction},
        headers=service.headers("cell"),
    )
    assert as_json.status_code == 422
    assert as_json.json()["error"]["field"] == "instruction"


def test_a_1000_character_instruction_is_accepted(service: Service, photo: bytes) -> None:
    assert service.recommend(photo, "a" * 1000).status_code == 200


@pytest.mark.usefixtures("nothing_stored")
def test_unknown_fields_are_422(service: Service, photo: bytes) -> None:
    error = assert_error(service.recommend(photo, priority="high"), 422, "invalid_request")
    assert error["field"] == "priority"
    response = service.client.post(
        "/v1/recommend",
        json={
            "image_base64": base64.b64encode(photo).decode(),
            "instruction": "check the pads",
            "priority": "high",
        },
        headers=service.headers("cell"),
    )
    assert_error(response, 422, "validation_error")
    assert response.json()["error"]["field"] == "priority"


@pytest.mark.usefixtures("nothing_stored")
def test_missing_or_malformed_parts_are_422(service: Service, photo: bytes) -> None:
    headers = service.headers("cell")
    no_image = service.client.post(
        "/v1/recommend",
        data={"instruction": "check the pads"},
        files={"x": ("", b"")},
        headers=headers,
    )
    assert no_image.status_code == 422
    bad_base64 = service.client.post(
        "/v1/recommend",
        json={"image_base64": "not base64!", "instruction": "check the pads"},
        headers=headers,
    )
    assert bad_base64.json()["error"]["field"] == "image_base64"
    not_json = service.client.post(
        "/v1/recommend",
        content=b"{",
        headers={**headers, "Content-Type": "application/json"},
    )
    assert not_json.status_code == 422
    assert set(not_json.json()) == {"error"}


@pytest.mark.usefixtures("nothing_stored")
@pytest.mark.parametrize(
    "content_type", ["text/plain", "application/x-www-form-urlencoded", "image/jpeg", None]
)
def test_a_wrong_content_type_is_415(
    service: Service, photo: bytes, content_type: str | None
) -> None:
    headers = service.headers("cell")
    if content_type is not None:
        headers["Content-Type"] = content_type
    response = service.client.post("/v1/recommend", content=photo, headers=headers)
    assert_error(response, 415, "unsupported_media_type")


def test_every_accepted_format_is_answered_and_stored_by_type(service: Service) -> None:
    for index, (fmt, media_type) in enumerate(
        [("JPEG", "image/jpeg"), ("PNG", "image/png"), ("BMP", "image/bmp"), ("TIFF", "image/tiff")]
    ):
        data = encoded(fmt, size=(80, 60), seed=index)
        assert service.recommend(data).status_code == 200, fmt
        with service.session() as session:
            stored = service.state.photos.read(session, hashlib.sha256(data).hexdigest())
        assert stored == (data, media_type)
    assert service.count(RecommendationRecord) == 4


@pytest.mark.parametrize("path", ["/v1/review/queue", "/v1/samples"])
def test_page_offsets_beyond_the_databases_integers_are_422(service: Service, path: str) -> None:
    headers = service.headers("admin")
    assert (
        service.client.get(path, params={"offset": 2**31 - 1}, headers=headers).status_code == 200
    )
    response = service.client.get(path, params={"offset": 2**63}, headers=headers)
    assert_error(response, 422, "validation_error")
