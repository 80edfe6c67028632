"""The checker's input: triplets as given, read leniently from a manifest, and their embeddings.

:func:`scanhd.dataset.read_dataset` refuses a manifest whose parameters are not levels of the
profile, which is right for training but not for checking: an out-of-profile value is exactly
what the ``physical`` check must report on that sample. So the checker reads the same manifest
format itself and keeps parameters and slots as written; only a file that is not a manifest
(missing, not JSON, fields missing or of the wrong type, photos that do not exist) is an error.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanhd.arrays import FloatArray, IntArray
from scanhd.dataset import FIELDS, MANIFEST, OPTIONAL_FIELDS, parse_record
from scanhd.encoders.cache import EmbeddingCache
from scanhd.errors import DatasetError, ImageError, InstructionError
from scanhd.validation import check_instruction

_OBJECT_FIELDS = ("parameters", "slots")


@dataclass(frozen=True)
class Triplet:
    """One ``(t, o, s, theta)`` to check: instruction, parameters, slots, where it comes from.

    The observation ``o`` travels separately as an embedding row (see :class:`Embeddings`).
    ``parameters`` and ``slots`` are kept exactly as given; judging them is the checks' job.
    ``object`` is the manifest's label: it trains the object recogniser of a reference set and
    is never used to judge the sample itself.
    """

    id: str
    instruction: str
    parameters: Mapping[str, object]
    slots: Mapping[str, object] | None = None
    key: str | None = None
    object: str | None = None
    image: Path | None = None
    line: int = 0
    """Manifest line the triplet was read from (0 when it did not come from a file)."""


@dataclass(frozen=True)
class Embeddings:
    """Photo and instruction embeddings of ``n`` triplets, row ``i`` for triplet ``i``."""

    images: FloatArray
    """``(n, d_o)`` float32."""
    texts: FloatArray
    """``(n, d_t)`` float32."""

    def __post_init__(self) -> None:
        if self.images.ndim != 2 or self.texts.ndim != 2 or len(self.images) != len(self.texts):
            raise ValueError(
                f"embeddings must be (n, d_o) and (n, d_t) with the same n, got "
                f"{self.images.shape} and {self.texts.shape}"
            )

    def __len__(self) -> int:
        return len(self.images)

    def rows(self, indices: Sequence[int] | IntArray) -> Embeddings:
        """The embeddings of the triplets at ``indices``."""
        chosen = np.asarray(indices, dtype=np.int64)
        return Embeddings(self.images[chosen], self.texts[chosen])


def read_triplets(directory: str | Path) -> tuple[Triplet, ...]:
    """Every line of ``directory/manifest.jsonl`` as a triplet; raises :class:`DatasetError`."""
    root = Path(directory).resolve()
    manifest = root / MANIFEST
    if not root.is_dir():
        raise DatasetError(str(root), "no such data directory")
    try:
        text = manifest.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise DatasetError(str(manifest), f"missing: a data directory needs a {MANIFEST}") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise DatasetError(str(manifest), f"cannot be read ({exc})") from exc
    triplets: list[Triplet] = []
    seen: dict[str, int] = {}
    for number, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        triplet = _parse_line(line, str(manifest), number, root)
        if triplet.id in seen:
            raise DatasetError(
                str(manifest), f"duplicate id, first on line {seen[triplet.id]}", number, "id"
            )
        seen[triplet.id] = number
        triplets.append(triplet)
    if not triplets:
        raise DatasetError(str(manifest), "has no samples")
    return tuple(triplets)


def _parse_line(line: str, source: str, number: int, root: Path) -> Triplet:
    record = parse_record(line, source, number, FIELDS, optional=OPTIONAL_FIELDS)
    for name in (*FIELDS, *(name for name in OPTIONAL_FIELDS if name in record)):
        if name in _OBJECT_FIELDS or name == "instruction":
            continue
        if not isinstance(record[name], str) or not record[name].strip():
            raise DatasetError(source, "must be a non-empty string", number, name)
    for name in _OBJECT_FIELDS:
        if not isinstance(record[name], dict):
            raise DatasetError(source, "must be a JSON object", number, name)
    try:
        instruction = check_instruction(record["instruction"])
    except InstructionError as exc:
        raise DatasetError(source, str(exc), number, "instruction") from exc
    # Normalised but not resolved, as the training reader does, so symlinked folders work.
    image = Path(os.path.normpath(root / record["image"]))
    if not image.is_relative_to(root):
        raise DatasetError(source, "must stay inside the data directory", number, "image")
    if not image.is_file():
        raise DatasetError(source, f"no such file {image}", number, "image")
    return Triplet(
        id=record["id"],
        instruction=instruction,
        parameters=record["parameters"],
        slots=record["slots"],
        key=record["key"],
        object=record["object"],
        image=image,
        line=number,
    )


def embed_triplets(
    triplets: Sequence[Triplet], cache: EmbeddingCache, source: str, *, progress: bool = False
) -> Embeddings:
    """Embeddings of triplets read from a manifest; ``source`` names it in errors.

    A photo that cannot be read or decoded stops the run with its manifest line named.
    """
    paths: list[Path] = []
    for triplet in triplets:
        if triplet.image is None:
            raise DatasetError(source, "has no photo to embed", triplet.line or None, "image")
        paths.append(triplet.image)
    try:
        images = cache.embed_images(paths, progress=progress)
    except ImageError as error:
        line = next((t.line for t in triplets if str(t.image) == error.source), None)
        raise DatasetError(source, str(error), line, "image") from error
    texts = cache.embed_texts([triplet.instruction for triplet in triplets], progress=progress)
    return Embeddings(images, texts)
