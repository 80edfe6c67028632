"""What training triplets say beyond their parameters: the intent slots, the object, the target
region's surface and size.

These are training targets only. The readers of :mod:`scanhd.intent.readers` learn from them to
read the slots from an instruction and the object from a photo; at inference nothing but the
photo and the instruction is seen.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from scanhd.arrays import FloatArray

READ_SLOTS: tuple[str, ...] = ("coverage", "detail", "target")
"""The slots read from the instruction. The task is left out: it is the pair of its coverage and
its detail, each read better alone than the six tasks together."""
PHRASE_SLOTS: tuple[str, ...] = ("target",)
"""Slots whose values are phrases an operator says ("solder joints"): their readers also match
the instruction against the value's own embedding, so a value seen on one key is recognised."""


@dataclass(frozen=True)
class Annotations:
    """Per-sample slots, object and target surface of ``n`` training samples.

    Attributes:
        slots: per slot of :data:`READ_SLOTS`, ``n`` values (``None`` where unknown).
        objects: ``n`` object ids (``None`` where unknown).
        surfaces: ``n`` surface classes of the target region (``None`` where unknown).
        phrases: text embeddings ``(d_t,)`` of the values of :data:`PHRASE_SLOTS`, by value,
            made by the same encoder as the instructions.
        text_blocks: widths of the parts of a text embedding (the lite encoder's MiniLM part
            and its lexical part), summing to ``d_t``; one block when it has one part.
        sizes: ``n`` size classes of the target region (``None`` where unknown), or none at
            all: data that does not give sizes leaves the size unread.
        relit_images: ``(n, k, d_o)`` embeddings of each sample's photo under ``k`` generic
            room-light changes (:mod:`scanhd.encoders.relighting`), which the photo reader
            also learns from; ``None`` where none were made.
    """

    slots: Mapping[str, Sequence[str | None]]
    objects: Sequence[str | None]
    surfaces: Sequence[str | None]
    phrases: Mapping[str, FloatArray] = field(default_factory=dict)
    text_blocks: tuple[int, ...] = ()
    sizes: Sequence[str | None] = ()
    relit_images: FloatArray | None = None

    def __post_init__(self) -> None:
        n = len(self.objects)
        missing = [name for name in READ_SLOTS if name not in self.slots]
        if missing:
            raise ValueError(f"annotations need the slots {list(READ_SLOTS)}; missing {missing}")
        lengths = {len(self.surfaces), *(len(self.slots[name]) for name in READ_SLOTS)}
        if self.sizes:
            lengths.add(len(self.sizes))
        if lengths != {n}:
            raise ValueError("every annotation must have one value per sample")
        if self.relit_images is not None and (
            self.relit_images.ndim != 3 or self.relit_images.shape[0] != n
        ):
            raise ValueError(
                f"relit images must have shape ({n}, k, d), not {self.relit_images.shape}"
            )

    def __len__(self) -> int:
        return len(self.objects)

    @property
    def readable(self) -> bool:
        """Whether every field has a value on some sample, so that every reader can learn."""
        columns = [*(self.slots[name] for name in READ_SLOTS), self.objects, self.surfaces]
        return all(any(value is not None for value in column) for column in columns)

    def select(self, rows: Sequence[int] | np.ndarray) -> Annotations:
        """The annotations of ``rows``, in that order."""
        indices = [int(row) for row in rows]
        return Annotations(
            {name: [self.slots[name][i] for i in indices] for name in READ_SLOTS},
            [self.objects[i] for i in indices],
            [self.surfaces[i] for i in indices],
            self.phrases,
            self.text_blocks,
            [self.sizes[i] for i in indices] if self.sizes else (),
            None if self.relit_images is None else self.relit_images[indices],
        )

    def size_column(self) -> Sequence[str | None]:
        """The size of every sample, ``None`` throughout when the data gives none."""
        return self.sizes or [None] * len(self)
