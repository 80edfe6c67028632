"""The on-disk embedding cache, in front of the real lite encoder."""

from __future__ import annotations

import hashlib
import multiprocessing
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from scanhd.arrays import FloatArray
from scanhd.encoders import EmbeddingCache, LiteEncoder
from scanhd.encoders.relighting import relit_variant
from scanhd.errors import ImageError


class CountingEncoder:
    """A real encoder that also counts the photos and instructions it is asked to embed."""

    def __init__(self, inner: LiteEncoder, fingerprint_suffix: str = "") -> None:
        self.inner = inner
        self.suffix = fingerprint_suffix
        self.images_seen = 0
        self.texts_seen = 0

    @property
    def name(self) -> str:
        return self.inner.name

    @property
    def image_dim(self) -> int:
        return self.inner.image_dim

    @property
    def text_dim(self) -> int:
        return self.inner.text_dim

    @property
    def decode_size(self) -> tuple[int, int]:
        return self.inner.decode_size

    def fingerprint(self) -> str:
        return self.inner.fingerprint() + self.suffix

    def encode_images(self, images: Sequence[Image.Image]) -> FloatArray:
        self.images_seen += len(images)
        return self.inner.encode_images(images)

    def encode_texts(self, texts: Sequence[str]) -> FloatArray:
        self.texts_seen += len(texts)
        return self.inner.encode_texts(texts)


@pytest.fixture(scope="module")
def lite() -> LiteEncoder:
    return LiteEncoder()


@pytest.fixture()
def counting(lite: LiteEncoder) -> CountingEncoder:
    return CountingEncoder(lite)


def _photo(path: Path, seed: int, fmt: str = "JPEG") -> Path:
    rng = np.random.default_rng(seed)
    base = rng.uniform(40, 200, 3)
    pixels = base + rng.normal(0, 12, (120, 160, 3))
    pixels[30:90, 40:120] *= rng.uniform(0.2, 1.5)
    Image.fromarray(np.clip(pixels, 0, 255).astype(np.uint8)).save(path, fmt)
    return path


@pytest.fixture()
def photos(tmp_path: Path) -> list[Path]:
    folder = tmp_path / "photos"
    folder.mkdir()
    return [_photo(folder / f"p{i}.jpg", i) for i in range(6)]


def _shard_rows(cache: EmbeddingCache, kind: str) -> int:
    return sum(path.stat().st_size // 32 for path in (cache.directory / kind).glob("*.keys"))


def test_second_call_computes_nothing_and_returns_the_same(
    tmp_path: Path, counting: CountingEncoder, photos: list[Path]
) -> None:
    cache = EmbeddingCache(tmp_path / "cache", counting)
    first = cache.embed_images(photos)
    assert counting.images_seen == len(photos)
    second = cache.embed_images(photos)
    assert counting.images_seen == len(photos)
    np.testing.assert_array_equal(first, second)
    assert first.shape == (len(photos), counting.image_dim)
    assert first.dtype == np.float32


def test_results_follow_input_order_and_equal_direct_encoding(
    tmp_path: Path, counting: CountingEncoder, photos: list[Path], lite: LiteEncoder
) -> None:
    cache = EmbeddingCache(tmp_path / "cache", counting)
    cache.embed_images(photos[:3])
    order = [photos[4], photos[1], photos[5], photos[0]]
    embedded = cache.embed_images(order)
    direct = lite.encode_images([Image.open(path).convert("RGB") for path in order])
    np.testing.assert_array_equal(embedded, direct)
    assert counting.images_seen == 3 + 2


def test_duplicates_are_computed_once(
    tmp_path: Path, counting: CountingEncoder, photos: list[Path]
) -> None:
    copy = photos[0].with_name("copy-of-p0.jpg")
    copy.write_bytes(photos[0].read_bytes())
    cache = EmbeddingCache(tmp_path / "cache", counting)
    embedded = cache.embed_images([photos[0], photos[1], photos[0], copy])
    assert counting.images_seen == 2
    np.testing.assert_array_equal(embedded[0], embedded[2])
    np.testing.assert_array_equal(embedded[0], embedded[3])
    assert _shard_rows(cache, "images") == 2


def test_cache_survives_reopening(
    tmp_path: Path, counting: CountingEncoder, photos: list[Path], lite: LiteEncoder
) -> None:
    first = EmbeddingCache(tmp_path / "cache", counting).embed_images(photos)
    reopened_counter = CountingEncoder(lite)
    reopened = EmbeddingCache(tmp_path / "cache", reopened_counter)
    np.testing.assert_array_equal(reopened.embed_images(photos), first)
    assert reopened_counter.images_seen == 0


def test_edited_photo_is_recomputed(
    tmp_path: Path, counting: CountingEncoder, photos: list[Path]
) -> None:
    cache = EmbeddingCache(tmp_path / "cache", counting)
    before = cache.embed_images(photos[:1])
    _photo(photos[0], 99)
    after = cache.embed_images(photos[:1])
    assert counting.images_seen == 2
    assert not np.array_equal(before, after)


def test_another_encoder_fingerprint_uses_its_own_entries(
    tmp_path: Path, counting: CountingEncoder, photos: list[Path], lite: LiteEncoder
) -> None:
    EmbeddingCache(tmp_path / "cache", counting).embed_images(photos)
    other = CountingEncoder(lite, fingerprint_suffix=":v2")
    other_cache = EmbeddingCache(tmp_path / "cache", other)
    other_cache.embed_images(photos)
    assert other.images_seen == len(photos)
    assert other_cache.directory != EmbeddingCache(tmp_path / "cache", counting).directory


def test_corrupt_photo_raises_naming_the_file_and_stores_nothing_for_it(
    tmp_path: Path, counting: CountingEncoder, photos: list[Path]
) -> None:
    broken = photos[0].with_name("broken.jpg")
    broken.write_bytes(photos[0].read_bytes()[:200])
    cache = EmbeddingCache(tmp_path / "cache", counting)
    cache.embed_images(photos[:2])
    with pytest.raises(ImageError) as raised:
        cache.embed_images([photos[2], broken, photos[3]], batch_size=1)
    assert str(broken) in str(raised.value)
    assert raised.value.reason in ("corrupt", "unsupported_format")
    # The photo before the broken one was computed and kept; none is stored for the broken one.
    assert _shard_rows(cache, "images") == 3
    counting.images_seen = 0
    cache.embed_images(photos[:4])
    assert counting.images_seen == 1


def test_missing_photo_raises_naming_the_file(
    tmp_path: Path, counting: CountingEncoder, photos: list[Path]
) -> None:
    cache = EmbeddingCache(tmp_path / "cache", counting)
    missing = photos[0].with_name("nowhere.jpg")
    with pytest.raises(ImageError, match=r"nowhere\.jpg") as raised:
        cache.embed_images([photos[0], missing])
    assert raised.value.reason == "missing"
    assert counting.images_seen == 0


def test_text_file_posing_as_photo_is_refused(
    tmp_path: Path, counting: CountingEncoder, photos: list[Path]
) -> None:
    fake = photos[0].with_name("notes.jpg")
    fake.write_text("not an image")
    with pytest.raises(ImageError, match=r"notes\.jpg"):
        EmbeddingCache(tmp_path / "cache", counting).embed_images([fake])


def test_png_and_jpeg_of_the_same_pixels_are_distinct_entries(
    tmp_path: Path, counting: CountingEncoder
) -> None:
    jpeg = _photo(tmp_path / "a.jpg", 5)
    png = _photo(tmp_path / "a.png", 5, "PNG")
    EmbeddingCache(tmp_path / "cache", counting).embed_images([jpeg, png])
    assert counting.images_seen == 2


def test_a_damaged_shard_is_skipped_and_recomputed(
    tmp_path: Path, counting: CountingEncoder, photos: list[Path]
) -> None:
    cache = EmbeddingCache(tmp_path / "cache", counting)
    expected = cache.embed_images(photos)
    (array,) = (cache.directory / "images").glob("*.npy")
    array.write_bytes(array.read_bytes()[:100])
    counting.images_seen = 0
    with pytest.warns(UserWarning, match="cache shard skipped"):
        reopened = EmbeddingCache(tmp_path / "cache", counting)
    np.testing.assert_array_equal(reopened.embed_images(photos), expected)
    assert counting.images_seen == len(photos)


def test_progress_bar_is_shown_only_when_asked(
    tmp_path: Path,
    counting: CountingEncoder,
    photos: list[Path],
    capsys: pytest.CaptureFixture[str],
) -> None:
    cache = EmbeddingCache(tmp_path / "cache", counting)
    cache.embed_images(photos[:2])
    assert "embedding photos" not in capsys.readouterr().err
    cache.embed_images(photos[2:], progress=True)
    assert "embedding photos" in capsys.readouterr().err


def test_empty_input_gives_an_empty_matrix(tmp_path: Path, counting: CountingEncoder) -> None:
    cache = EmbeddingCache(tmp_path / "cache", counting)
    assert cache.embed_images([]).shape == (0, counting.image_dim)


def _embed_in_child(root: str, paths: list[str]) -> None:
    EmbeddingCache(root, LiteEncoder()).embed_images([Path(path) for path in paths], batch_size=2)


def test_concurrent_processes_share_the_cache_safely(
    tmp_path: Path, counting: CountingEncoder, photos: list[Path], lite: LiteEncoder
) -> None:
    root = str(tmp_path / "cache")
    # Spawned, not forked: the parent may hold torch thread pools that a fork would copy.
    context = multiprocessing.get_context("spawn")
    halves = [[str(p) for p in photos[:4]], [str(p) for p in photos[2:]]]
    workers = [context.Process(target=_embed_in_child, args=(root, half)) for half in halves]
    for worker in workers:
        worker.start()
    for worker in workers:
        worker.join(timeout=120)
        assert worker.exitcode == 0
    cache = EmbeddingCache(root, counting)
    embedded = cache.embed_images(photos)
    assert counting.images_seen == 0
    direct = lite.encode_images([Image.open(path).convert("RGB") for path in photos])
    np.testing.assert_array_equal(embedded, direct)
    assert not list((tmp_path / "cache").rglob("*.tmp"))


def test_texts_are_cached_deduplicated_and_ordered(
    tmp_path: Path, counting: CountingEncoder
) -> None:
    texts = [
        "check the solder joints up close",
        "scan the whole thing",
        "check the solder joints up close",
    ]
    cache = EmbeddingCache(tmp_path / "cache", counting)
    embedded = cache.embed_texts(texts)
    assert counting.texts_seen == 2
    assert embedded.shape == (3, counting.text_dim)
    np.testing.assert_array_equal(embedded[0], embedded[2])
    assert not np.array_equal(embedded[0], embedded[1])
    reversed_order = EmbeddingCache(tmp_path / "cache", counting).embed_texts(texts[::-1])
    assert counting.texts_seen == 2
    np.testing.assert_array_equal(reversed_order, embedded[::-1])
    np.testing.assert_allclose(embedded, counting.inner.encode_texts(texts), atol=1e-6)


def test_relit_photos_are_embedded_per_variant_cached_and_reproducible(
    tmp_path: Path, counting: CountingEncoder, photos: list[Path], lite: LiteEncoder
) -> None:
    large = tmp_path / "large.png"
    Image.open(photos[0]).resize((640, 480)).save(large)
    paths = [photos[1], large, photos[2]]
    cache = EmbeddingCache(tmp_path / "cache", counting)
    relit = cache.embed_relit_images(paths, 2, 1.0)
    assert relit.shape == (3, 2, counting.image_dim) and relit.dtype == np.float32
    assert counting.images_seen == 6
    # Relit at the encoder's 160x120 input size: the large photo is reduced first.
    sources = [Image.open(path).convert("RGB") for path in paths]
    sources[1] = sources[1].reduce(4)
    digests = [hashlib.sha256(path.read_bytes()).digest() for path in paths]
    for row, (source, digest) in enumerate(zip(sources, digests, strict=True)):
        direct = lite.encode_images([relit_variant(source, digest, k, 1.0) for k in range(2)])
        np.testing.assert_array_equal(relit[row], direct)
    assert not np.array_equal(relit[:, 0], cache.embed_images(paths))
    assert counting.images_seen == 6 + 3
    # A third variant computes only that one; another strength is another variant.
    more = EmbeddingCache(tmp_path / "cache", counting).embed_relit_images(paths, 3, 1.0)
    assert counting.images_seen == 9 + 3
    np.testing.assert_array_equal(more[:, :2], relit)
    stronger = cache.embed_relit_images(paths, 1, 2.0)
    assert counting.images_seen == 12 + 3
    assert not np.array_equal(stronger[:, 0], relit[:, 0])


def test_relit_photos_named_by_content_share_the_entries_of_their_files(
    tmp_path: Path, counting: CountingEncoder, photos: list[Path]
) -> None:
    # A store keeps photos by the sha256 of their bytes, not as files: the same variants, each
    # photo decoded once for all of its variants and not at all when they are cached.
    digests = [hashlib.sha256(path.read_bytes()).digest() for path in photos]
    source = dict(zip(digests, photos, strict=True))
    decoded: list[bytes] = []

    def decode(digest: bytes) -> Image.Image:
        decoded.append(digest)
        return Image.open(source[digest]).convert("RGB")

    cache = EmbeddingCache(tmp_path / "cache", counting)
    relit = cache.embed_relit_photos(digests, decode, 2, 1.0)
    assert decoded == digests
    reopened = EmbeddingCache(tmp_path / "cache", counting)
    np.testing.assert_array_equal(reopened.embed_relit_images(photos, 2, 1.0), relit)
    assert counting.images_seen == 2 * len(photos)
    np.testing.assert_array_equal(reopened.embed_relit_photos(digests, decode, 2, 1.0), relit)
    assert decoded == digests
