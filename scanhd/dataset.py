"""Reading labelled data in the manifest format.

A dataset is a directory with ``manifest.jsonl`` and image files. Each line is one instance::

    {"id": ..., "image": "images/0001.jpg", "instruction": ..., "parameters": {5 values},
     "slots": {"task", "coverage", "target", "detail"}, "object": ..., "category": ...,
     "surface": ..., "position": ..., "rotation": ..., "lighting": ..., "key": ...,
     "size": ... (optional)}

The default world is written in this format, and a plant imports its own labelled data the same
way. Every line is validated: an error names the file, the line and the field.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from scanhd.arrays import IntArray
from scanhd.errors import DatasetError, InstructionError, InvalidConfigurationError
from scanhd.profile import Level, SensorProfile
from scanhd.validation import check_instruction

MANIFEST = "manifest.jsonl"
FIELDS = (
    "id",
    "image",
    "instruction",
    "parameters",
    "slots",
    "object",
    "category",
    "surface",
    "position",
    "rotation",
    "lighting",
    "key",
)
OPTIONAL_FIELDS = ("size",)
"""Fields a line may leave out: ``size``, the target region's size class (``large`` or
``small`` in the default world), which a manifest written before it existed does not have."""
SLOT_FIELDS = ("task", "coverage", "target", "detail")
_STRUCTURED_FIELDS = ("instruction", "parameters", "slots")
_TEXT_FIELDS = tuple(name for name in FIELDS if name not in _STRUCTURED_FIELDS)


@dataclass(frozen=True)
class Sample:
    """One instruction-observation-parameter instance."""

    id: str
    image: Path
    """Absolute path of the photo."""
    instruction: str
    parameters: dict[str, Level]
    slots: dict[str, str]
    object: str
    category: str
    surface: str
    position: str
    rotation: str
    lighting: str
    key: str
    size: str | None = None
    """Size class of the target region, where the manifest gives it."""
    line: int = 0
    """Line of the manifest the sample was read from (not part of the format)."""

    def to_json(self, root: Path) -> dict[str, Any]:
        """The manifest line of this sample, with the image path relative to ``root``."""
        return {
            "id": self.id,
            "image": self.image.relative_to(root).as_posix(),
            "instruction": self.instruction,
            "parameters": self.parameters,
            "slots": self.slots,
            "object": self.object,
            "category": self.category,
            "surface": self.surface,
            "position": self.position,
            "rotation": self.rotation,
            "lighting": self.lighting,
            "key": self.key,
            **({} if self.size is None else {"size": self.size}),
        }


@dataclass(frozen=True)
class Dataset:
    """The validated samples of one directory, with their level indices."""

    root: Path
    samples: tuple[Sample, ...]
    targets: IntArray
    """Level index per sample and parameter, ``(n, P)`` in profile order."""
    content_hash: str
    """sha256 of the manifest bytes: identifies the training data of a model."""

    def __len__(self) -> int:
        return len(self.samples)

    def __iter__(self) -> Iterator[Sample]:
        return iter(self.samples)

    def column(self, field: str) -> list[str]:
        """One string field of every sample, for example ``key`` or ``lighting``."""
        return [str(getattr(sample, field)) for sample in self.samples]

    def require_two_keys(self, purpose: str) -> None:
        """Refuse, naming the manifest, a dataset whose samples share fewer than two distinct
        keys: ``purpose`` needs keys on both sides of a split."""
        distinct = len(set(self.column("key")))
        if distinct < 2:
            raise DatasetError(
                str(self.root / MANIFEST),
                f"{purpose} needs at least two distinct keys; the samples have {distinct}",
            )

    def line_of_image(self, image: str | None) -> int | None:
        """The manifest line of the first sample whose photo is ``image``, if any."""
        for sample in self.samples:
            if str(sample.image) == image:
                return sample.line
        return None

    def subset(self, indices: IntArray) -> Dataset:
        """The samples at ``indices`` (same root and hash)."""
        return Dataset(
            self.root,
            tuple(self.samples[i] for i in indices),
            self.targets[indices],
            self.content_hash,
        )


def read_dataset(directory: str | Path, profile: SensorProfile) -> Dataset:
    """Read and validate ``directory/manifest.jsonl``; raises :class:`DatasetError`."""
    root = Path(directory).resolve()
    manifest = root / MANIFEST
    if not root.is_dir():
        raise DatasetError(str(root), "no such data directory")
    try:
        data = manifest.read_bytes()
    except FileNotFoundError as exc:
        raise DatasetError(str(manifest), f"missing: a data directory needs a {MANIFEST}") from exc
    except OSError as exc:
        raise DatasetError(str(manifest), f"cannot be read ({exc.strerror})") from exc
    samples: list[Sample] = []
    targets: list[list[int]] = []
    seen: dict[str, int] = {}
    for number, raw_line in enumerate(data.decode("utf-8", errors="strict").splitlines(), 1):
        if not raw_line.strip():
            continue
        sample, indices = _parse_line(raw_line, manifest, number, root, profile)
        if sample.id in seen:
            raise DatasetError(
                str(manifest), f"duplicate id, first on line {seen[sample.id]}", number, "id"
            )
        seen[sample.id] = number
        samples.append(sample)
        targets.append(indices)
    if not samples:
        raise DatasetError(str(manifest), "has no samples")
    return Dataset(
        root,
        tuple(samples),
        np.asarray(targets, dtype=np.int64),
        hashlib.sha256(data).hexdigest(),
    )


def parse_record(
    line: str,
    source: str,
    number: int,
    fields: Sequence[str],
    kind: str = "the manifest format",
    optional: Sequence[str] = (),
) -> dict[str, Any]:
    """One JSON-lines record holding every one of ``fields`` and perhaps some of ``optional``,
    nothing else; errors name the file, line and field."""
    try:
        record = json.loads(line)
    except json.JSONDecodeError as exc:
        raise DatasetError(source, f"not valid JSON ({exc.msg})", number) from exc
    if not isinstance(record, dict):
        raise DatasetError(source, "a line must be a JSON object", number)
    missing = [name for name in fields if name not in record]
    if missing:
        raise DatasetError(source, "missing", number, missing[0])
    unknown = sorted(set(record) - set(fields) - set(optional))
    if unknown:
        raise DatasetError(source, f"not a field of {kind}", number, unknown[0])
    return record


def _parse_line(
    raw_line: str, manifest: Path, number: int, root: Path, profile: SensorProfile
) -> tuple[Sample, list[int]]:
    source = str(manifest)
    record = parse_record(raw_line, source, number, FIELDS, optional=OPTIONAL_FIELDS)
    for name in (*_TEXT_FIELDS, *(name for name in OPTIONAL_FIELDS if name in record)):
        if not isinstance(record[name], str) or not record[name].strip():
            raise DatasetError(source, "must be a non-empty string", number, name)
    try:
        instruction = check_instruction(record["instruction"])
    except InstructionError as exc:
        raise DatasetError(source, str(exc), number, "instruction") from exc
    parameters = record["parameters"]
    if not isinstance(parameters, Mapping):
        raise DatasetError(source, "must be an object of the five parameters", number, "parameters")
    try:
        indices = profile.encode(parameters)
    except InvalidConfigurationError as exc:
        raise DatasetError(source, str(exc), number, f"parameters.{exc.field}") from exc
    slots = record["slots"]
    if not isinstance(slots, Mapping):
        raise DatasetError(source, "must be an object", number, "slots")
    for name in SLOT_FIELDS:
        if not isinstance(slots.get(name), str) or not slots[name].strip():
            raise DatasetError(source, "must be a non-empty string", number, f"slots.{name}")
    extra_slots = sorted(set(slots) - set(SLOT_FIELDS))
    if extra_slots:
        raise DatasetError(source, "not an intent slot", number, f"slots.{extra_slots[0]}")
    # Normalised but not resolved, so that a symlinked image folder stays usable.
    image = Path(os.path.normpath(root / record["image"]))
    if not image.is_relative_to(root):
        raise DatasetError(source, "must stay inside the data directory", number, "image")
    if not image.is_file():
        raise DatasetError(source, f"no such file {image}", number, "image")
    sample = Sample(
        id=record["id"],
        image=image,
        instruction=instruction,
        parameters=profile.decode(indices),
        slots={name: slots[name] for name in SLOT_FIELDS},
        object=record["object"],
        category=record["category"],
        surface=record["surface"],
        position=record["position"],
        rotation=record["rotation"],
        lighting=record["lighting"],
        key=record["key"],
        size=record.get("size"),
        line=number,
    )
    return sample, [indices[name] for name in profile.names]
