"""How sure a model is of a configuration: the smallest lead of a best level over the second.

Per parameter, the margin is the best level's similarity minus the second best's; the
configuration is as doubtful as its closest call, so a review item carries the smallest margin
and the parameter it belongs to (a reviewer looks there first).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class ParameterMargin:
    """The parameter whose best level leads its second by the least, and by how much."""

    parameter: str
    margin: float

    def to_json(self) -> dict[str, Any]:
        return {"parameter": self.parameter, "margin": self.margin}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> ParameterMargin:
        return cls(str(data["parameter"]), float(data["margin"]))


def smallest_margin(scores: Mapping[str, Iterable[float]]) -> ParameterMargin | None:
    """``{parameter: similarity of every level}`` -> its closest call; ``None`` when no
    parameter has two levels to compare."""
    closest: ParameterMargin | None = None
    for parameter, similarities in scores.items():
        ranked = sorted(map(float, similarities), reverse=True)
        if len(ranked) < 2:
            continue
        margin = ranked[0] - ranked[1]
        if closest is None or margin < closest.margin:
            closest = ParameterMargin(parameter, round(margin, 6))
    return closest
