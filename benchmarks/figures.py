"""Printing benchmark figures beside their targets, shared by every ``make bench`` section.

Each row is one figure: its name, the measured value, the target and the ratio of the two
(measured / target), then ``pass`` or ``MISS``. Figures without a target print the value only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

NAME_WIDTH = 56


@dataclass(frozen=True)
class Target:
    """A bound on a figure: ``value`` is an upper bound (``at_most``) or a lower one."""

    value: float
    at_most: bool = True

    def describe(self, unit: str) -> str:
        return f"{'<=' if self.at_most else '>='} {self.value:g} {unit}"

    def met(self, measured: float) -> bool:
        return measured <= self.value if self.at_most else measured >= self.value


def at_most(value: float) -> Target:
    return Target(value, at_most=True)


def at_least(value: float) -> Target:
    return Target(value, at_most=False)


def section(title: str) -> None:
    """A section heading with the column names."""
    print(f"\n{title}")
    print(f"  {'figure':<{NAME_WIDTH}} {'measured':>12} {'unit':<10} {'target':<18} ratio  ")


def row(name: str, value: float, unit: str, target: Target | None = None, note: str = "") -> None:
    """One figure; with a target, its ratio (measured / target) and whether it is met."""
    line = f"  {name:<{NAME_WIDTH}} {value:>12.3f} {unit:<10}"
    if target is not None:
        ratio = f"{value / target.value:5.2f}" if target.value else "    -"
        verdict = "pass" if target.met(value) else "MISS"
        line += f" {target.describe(unit):<18} {ratio}  {verdict}"
    if note:
        line += f"  ({note})"
    print(line.rstrip())


def percentiles_ms(samples_s: Sequence[float], quantiles: Sequence[float]) -> list[float]:
    """The given percentiles (0-100) of durations in seconds, in milliseconds."""
    values = np.percentile(np.asarray(samples_s, dtype=np.float64), list(quantiles))
    return [1e3 * float(value) for value in values]
