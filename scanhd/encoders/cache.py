"""Embeddings cached on disk by content hash.

Training embeds thousands of photos and instructions, and every experiment embeds the same ones
again; the cache makes that a lookup. An embedding is keyed by
``sha256(encoder fingerprint, kind, sha256(content))``, where the content is the photo file's
bytes or the instruction's UTF-8 text, so a renamed photo is still found, an edited one is
recomputed and another encoder never sees these embeddings.

Layout, under ``root/<encoder name>-<fingerprint hash>/<images|texts>/``: append-only shards,
each a ``<id>.npy`` array ``(m, dim)`` float32 and a ``<id>.keys`` file of ``m`` 32-byte keys.
Files are written to a temporary name, flushed to disk and renamed, the keys file last: a shard
exists for readers only once both are complete, so a crash leaves at most an unused array.
Shard ids are random, so concurrent processes never write the same file; if they compute the
same embedding twice, both copies are equal and either is used. Opening reads only the key
files and memory-maps the arrays, so a warm cache answers many thousands of lookups a second.
"""

from __future__ import annotations

import hashlib
import json
import os
import uuid
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from scanhd.arrays import FloatArray
from scanhd.encoders.base import Encoder
from scanhd.encoders.relighting import RELIGHTING_VERSION, relit_variant
from scanhd.errors import ImageError
from scanhd.images import decode_image, read_image_bytes

KEY_BYTES = 32
SHARD_ROWS = 2048  # embeddings per shard while computing: bounds the work a failure loses


class EmbeddingCache:
    """Disk cache of one encoder's photo and instruction embeddings.

    One instance serves one thread; any number of processes may share the directory.

    Args:
        root: cache directory; created if missing, shareable between encoders and processes.
        encoder: the encoder whose embeddings are cached and computed.
    """

    def __init__(self, root: str | Path, encoder: Encoder) -> None:
        self.encoder = encoder
        fingerprint = encoder.fingerprint()
        self._fingerprint = fingerprint.encode()
        tag = hashlib.sha256(self._fingerprint).hexdigest()[:16]
        self.directory = Path(root) / f"{encoder.name}-{tag}"
        self._images = _ShardStore(self.directory / "images", encoder.image_dim)
        self._texts = _ShardStore(self.directory / "texts", encoder.text_dim)
        _write_description(self.directory, encoder, fingerprint)

    def embed_images(
        self, paths: Sequence[str | Path], *, progress: bool = False, batch_size: int = 64
    ) -> FloatArray:
        """Photo files ``(n,)`` -> ``(n, image_dim)`` float32, in input order.

        Only photos whose bytes are not cached yet are decoded and embedded, each distinct
        content once. Raises :class:`ImageError` naming the file for a missing, unreadable or
        undecodable photo; embeddings computed before it are kept, none is stored for it.
        """
        digests = [hashlib.sha256(read_image_bytes(Path(path))).digest() for path in paths]
        sources = dict(zip(digests, (Path(path) for path in paths), strict=True))

        def compute(batch: list[bytes]) -> FloatArray:
            return self.encoder.encode_images(
                [_decode(sources[digest], digest, self.encoder.decode_size) for digest in batch]
            )

        return self._embed(self._images, "photo", digests, compute, progress, batch_size)

    def embed_relit_images(
        self,
        paths: Sequence[str | Path],
        count: int,
        strength: float,
        *,
        progress: bool = False,
        batch_size: int = 64,
    ) -> FloatArray:
        """Photo files ``(n,)`` -> ``(n, count, image_dim)``: each photo's embeddings under
        ``count`` generic room-light changes of ``strength``
        (:func:`~scanhd.encoders.relighting.relit_variant`).

        A photo is relit as it is decoded for the encoder (at its ``decode_size``), where
        decoding has already averaged the sensor's pixels. Each variant is cached under the
        photo's content, its index and the strength, so a larger ``count`` computes only the
        variants that are new.
        """
        digests = [hashlib.sha256(read_image_bytes(Path(path))).digest() for path in paths]
        sources = dict(zip(digests, (Path(path) for path in paths), strict=True))
        return self.embed_relit_photos(
            digests,
            lambda digest: _decode(sources[digest], digest, self.encoder.decode_size),
            count,
            strength,
            progress=progress,
            batch_size=batch_size,
        )

    def embed_relit_photos(
        self,
        digests: Sequence[bytes],
        decode: Callable[[bytes], Image.Image],
        count: int,
        strength: float,
        *,
        progress: bool = False,
        batch_size: int = 64,
    ) -> FloatArray:
        """:meth:`embed_relit_images` of photos named by the sha256 ``digests`` of their bytes,
        wherever they are kept: ``decode`` gives a digest's photo decoded to at least the
        encoder's ``decode_size``, and is called only for photos with a variant not cached."""
        variants = [
            digest + index.to_bytes(2, "big") for digest in digests for index in range(count)
        ]

        def compute(batch: list[bytes]) -> FloatArray:
            relit = []
            decoded: tuple[bytes, Image.Image] | None = None
            for variant in batch:
                digest, index = variant[:32], int.from_bytes(variant[32:], "big")
                if decoded is None or decoded[0] != digest:  # a photo's variants come together
                    decoded = (digest, decode(digest))
                relit.append(relit_variant(decoded[1], digest, index, strength))
            return self.encoder.encode_images(relit)

        kind = f"photo-relit:{RELIGHTING_VERSION}:{strength!r}"
        vectors = self._embed(
            self._images, kind, variants, compute, progress, batch_size, "relit photo"
        )
        return vectors.reshape(len(digests), count, self.encoder.image_dim)

    def embed_texts(
        self, texts: Sequence[str], *, progress: bool = False, batch_size: int = 256
    ) -> FloatArray:
        """Instructions ``(n,)`` -> ``(n, text_dim)`` float32, in input order.

        Only instructions not cached yet are embedded, each distinct text once.
        """
        digests = [hashlib.sha256(text.encode("utf-8")).digest() for text in texts]
        sources = dict(zip(digests, texts, strict=True))

        def compute(batch: list[bytes]) -> FloatArray:
            return self.encoder.encode_texts([sources[digest] for digest in batch])

        return self._embed(self._texts, "instruction", digests, compute, progress, batch_size)

    def _embed(
        self,
        store: _ShardStore,
        kind: str,
        digests: list[bytes],
        compute: Callable[[list[bytes]], FloatArray],
        progress: bool,
        batch_size: int,
        label: str | None = None,
    ) -> FloatArray:
        keys = [self._key(kind, digest) for digest in digests]
        missing = store.missing(keys)
        if missing:
            digest_of = dict(zip(keys, digests, strict=True))
            bar = tqdm(
                total=len(missing),
                unit=label or kind,
                desc=f"embedding {label or kind}s",
                disable=not progress,
            )
            with bar, store.writer() as write:
                for batch in _batches(missing, batch_size):
                    vectors = compute([digest_of[key] for key in batch])
                    write(batch, vectors)
                    bar.update(len(batch))
        return store.get(keys)

    def _key(self, kind: str, digest: bytes) -> bytes:
        return hashlib.sha256(self._fingerprint + b"\0" + kind.encode() + b"\0" + digest).digest()


def _batches(items: list[bytes], size: int) -> Iterator[list[bytes]]:
    for start in range(0, len(items), size):
        yield items[start : start + size]


def _decode(path: Path, digest: bytes, min_size: tuple[int, int]) -> Image.Image:
    """Decode ``path`` to no less than ``min_size``, refusing a file whose bytes changed since
    they were hashed."""
    data = read_image_bytes(path)
    if hashlib.sha256(data).digest() != digest:
        raise ImageError(
            "unreadable", f"{path}: the file changed while it was being embedded", source=str(path)
        )
    return decode_image(data, name=str(path), min_size=min_size)


def _write_description(directory: Path, encoder: Encoder, fingerprint: str) -> None:
    """Leave a human-readable note of which encoder a cache directory belongs to."""
    path = directory / "encoder.json"
    if path.exists():
        return
    directory.mkdir(parents=True, exist_ok=True)
    description = {
        "name": encoder.name,
        "fingerprint": fingerprint,
        "image_dim": encoder.image_dim,
        "text_dim": encoder.text_dim,
    }
    _atomic_write(path, json.dumps(description, indent=2).encode() + b"\n")


def _atomic_write(path: Path, data: bytes) -> None:
    temporary = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    with temporary.open("wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(temporary, path)


class _ShardStore:
    """Append-only key -> vector store of one dimension in one directory."""

    def __init__(self, directory: Path, dim: int) -> None:
        self.directory = directory
        self.dim = dim
        directory.mkdir(parents=True, exist_ok=True)
        self._index: dict[bytes, tuple[int, int]] = {}
        self._shards: list[np.ndarray] = []
        self._seen: set[str] = set()
        self._refresh()

    def missing(self, keys: Sequence[bytes]) -> list[bytes]:
        """Distinct keys not stored yet, in first-seen order; picks up other writers' shards."""
        absent = [key for key in dict.fromkeys(keys) if key not in self._index]
        if absent:
            self._refresh()
            absent = [key for key in absent if key not in self._index]
        return absent

    def get(self, keys: Sequence[bytes]) -> FloatArray:
        """Stored vectors of ``keys`` -> ``(len(keys), dim)``; every key must be stored."""
        out = np.empty((len(keys), self.dim), dtype=np.float32)
        locations = np.array([self._index[key] for key in keys], dtype=np.int64).reshape(-1, 2)
        for shard in np.unique(locations[:, 0]):
            rows = np.flatnonzero(locations[:, 0] == shard)
            out[rows] = self._shards[shard][locations[rows, 1]]
        return out

    def writer(self) -> _ShardWriter:
        return _ShardWriter(self)

    def _refresh(self) -> None:
        for keys_path in sorted(self.directory.glob("*.keys")):
            if keys_path.stem not in self._seen:
                self._seen.add(keys_path.stem)
                self._open(keys_path)

    def _open(self, keys_path: Path) -> None:
        keys = keys_path.read_bytes()
        array_path = keys_path.with_suffix(".npy")
        try:
            vectors = np.load(array_path, mmap_mode="r")
        except (OSError, ValueError) as exc:
            warnings.warn(f"{array_path}: unreadable cache shard skipped ({exc})", stacklevel=3)
            return
        rows = len(keys) // KEY_BYTES
        if (
            len(keys) % KEY_BYTES
            or vectors.shape != (rows, self.dim)
            or vectors.dtype != np.float32
        ):
            warnings.warn(f"{array_path}: malformed cache shard skipped", stacklevel=3)
            return
        shard = len(self._shards)
        self._shards.append(vectors)
        for row in range(rows):
            self._index.setdefault(keys[row * KEY_BYTES : (row + 1) * KEY_BYTES], (shard, row))

    def add(self, keys: list[bytes], vectors: FloatArray) -> None:
        """Write one shard of ``(len(keys), dim)`` vectors and index it."""
        shard_id = uuid.uuid4().hex
        array_path = self.directory / f"{shard_id}.npy"
        temporary = self.directory / f".{shard_id}.npy.tmp"
        with temporary.open("wb") as handle:
            np.save(handle, np.ascontiguousarray(vectors, dtype=np.float32))
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, array_path)
        # The keys file commits the shard, so it goes last.
        _atomic_write(self.directory / f"{shard_id}.keys", b"".join(keys))
        self._seen.add(shard_id)
        self._open(self.directory / f"{shard_id}.keys")


class _ShardWriter:
    """Collects computed vectors and writes them as shards of up to :data:`SHARD_ROWS`.

    Used as a context manager: whatever was computed is written on exit, also when the
    computation failed part-way, so that work is not lost.
    """

    def __init__(self, store: _ShardStore) -> None:
        self.store = store
        self._keys: list[bytes] = []
        self._vectors: list[FloatArray] = []

    def __enter__(self) -> Callable[[list[bytes], FloatArray], None]:
        return self.write

    def __exit__(self, *exc_info: object) -> None:
        self.flush()

    def write(self, keys: list[bytes], vectors: FloatArray) -> None:
        if vectors.shape != (len(keys), self.store.dim):
            raise ValueError(
                f"encoder returned shape {vectors.shape} for {len(keys)} inputs of "
                f"dimension {self.store.dim}"
            )
        self._keys.extend(keys)
        self._vectors.append(vectors)
        if len(self._keys) >= SHARD_ROWS:
            self.flush()

    def flush(self) -> None:
        if self._keys:
            self.store.add(self._keys, np.concatenate(self._vectors))
            self._keys, self._vectors = [], []
