"""The recommender's hyperparameters, declared once.

:class:`~scanhd.recommender.ScanHDRecommender` takes a :class:`Hyperparameters`, the artifact
manifest records :meth:`Hyperparameters.to_json`, :class:`~scanhd.training.TrainingConfig`
extends it with the settings of a training run, and ``scanhd train`` makes one option of each
field, with the field's ``help``. The defaults were chosen on validation keys; each default's
docstring names the section of ``docs/experiments.md`` that chose it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Literal, get_args, get_origin, get_type_hints

from scanhd.hd.configurations import DEFAULT_UNKNOWN_PENALTY
from scanhd.hd.encoding import (
    DEFAULT_BINDING,
    DEFAULT_IMAGE_OFFSET,
    DEFAULT_UNIMODAL_SHARE,
    Binding,
)
from scanhd.hd.memory import DEFAULT_MARGIN
from scanhd.intent.readers import Modalities

Encoding = Literal["slots", "projection"]
DEFAULT_ENCODING: Encoding = "slots"
"""The slots encoding; chosen over the projection encoding in "Settings of the readers and the
slot blocks" (docs/experiments.md)."""
Readouts = Literal["by_driver", "whole"]
DEFAULT_READOUTS: Readouts = "by_driver"
"""Each memory read from the segments its parameter's driver names; chosen in "The projection
encoding, in the order it was made" (docs/experiments.md). The slots encoding reads the whole
hypervector whatever this says."""
DEFAULT_RELIT_VIEWS = 2
"""Each training photo also enters the photo reader's fit under 2 generic room-light changes
(:mod:`scanhd.encoders.relighting`). On validation keys (seeds 0-2) this gave 89.4 average and
74.4 all-five Exact in the row split and 85.7 and 68.2 with a lighting held out, against 88.8,
72.9, 84.4 and 65.0 with the photos only ("Relit training photos for the photo reader",
docs/experiments.md)."""
DEFAULT_RELIGHTING_STRENGTH = 1.0
"""The ranges of :mod:`scanhd.encoders.relighting` as declared there: with 2 relit views the
target's surface was read right on 78.0% of the views of a held-out lighting at strength 1,
77.0% at 0.5 (the same section)."""


@dataclass(frozen=True)
class Hyperparameters:
    """Everything a :class:`~scanhd.recommender.ScanHDRecommender` is configured by.

    ``dim``, ``epochs`` and ``batch_size`` were compared in "The projection encoding, in the
    order it was made" (docs/experiments.md): other values gained nothing.
    """

    dim: int = field(default=10_000, metadata={"help": "hypervector dimension D"})
    binding: Binding = field(
        default=DEFAULT_BINDING,
        metadata={"help": "how the projection encoding combines photo and instruction"},
    )
    unimodal_share: float = field(
        default=DEFAULT_UNIMODAL_SHARE,
        metadata={
            "help": "share of the dimensions that carry photo and instruction unbound "
            "(projection encoding)"
        },
    )
    image_offset: float = field(
        default=DEFAULT_IMAGE_OFFSET,
        metadata={
            "help": "scale of the random offsets in the photo's sign projection; 0 projects "
            "through zero (projection encoding)"
        },
    )
    epochs: int = field(default=20, metadata={"help": "refinement epochs of every memory"})
    batch_size: int = field(
        default=16, metadata={"help": "samples scored against the same class hypervectors"}
    )
    margin: float = field(
        default=DEFAULT_MARGIN, metadata={"help": "refinement margin (0: paper rule)"}
    )
    seed: int = field(
        default=0,
        metadata={
            "help": "seed of the projections, of the refinement order and, in training, of the "
            "validation keys"
        },
    )
    modalities: Modalities = field(
        default="both",
        metadata={"help": "what the model sees: both, or the photo or the instruction alone"},
    )
    unknown_penalty: float = field(
        default=DEFAULT_UNKNOWN_PENALTY,
        metadata={
            "help": "score an unseen configuration pays in the joint decoding "
            "(0: each parameter alone)"
        },
    )
    readouts: Readouts = field(
        default=DEFAULT_READOUTS,
        metadata={
            "help": "read each memory from the segments its profile's driven_by names, or from "
            "all (projection encoding)"
        },
    )
    encoding: Encoding = field(
        default=DEFAULT_ENCODING,
        metadata={
            "help": "read the intent slots, object and surface and encode those (slots), or "
            "project the embeddings themselves (projection)"
        },
    )
    relit_views: int = field(
        default=DEFAULT_RELIT_VIEWS,
        metadata={
            "help": "generic room-light changes of each training photo that the photo reader "
            "also learns from (slots encoding; 0: the photos only)"
        },
    )
    relighting_strength: float = field(
        default=DEFAULT_RELIGHTING_STRENGTH,
        metadata={"help": "scale of every range of those light changes"},
    )

    def __post_init__(self) -> None:
        for name, least in (("dim", 1), ("epochs", 0), ("batch_size", 1), ("relit_views", 0)):
            if not getattr(self, name) >= least:
                raise ValueError(f"{name} must be at least {least}, not {getattr(self, name)!r}")
        for name in ("image_offset", "margin", "unknown_penalty", "relighting_strength"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be 0 or more, not {getattr(self, name)!r}")
        if not 0 <= self.unimodal_share <= 1:
            raise ValueError(f"unimodal_share must lie in 0..1, not {self.unimodal_share!r}")
        for name, kind in get_type_hints(Hyperparameters).items():
            if get_origin(kind) is Literal and getattr(self, name) not in get_args(kind):
                raise ValueError(
                    f"{name} must be one of {get_args(kind)}, not {getattr(self, name)!r}"
                )

    def to_json(self) -> dict[str, Any]:
        """The hyperparameters alone (also of a subclass such as a training configuration)."""
        return {item.name: getattr(self, item.name) for item in fields(Hyperparameters)}
