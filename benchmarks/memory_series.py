"""The soak's memory series: resident memory of each worker over time, and the promotions.

Written as a CSV and a plot (``memory.csv``, ``memory.png``) so growth can be read as steps (at a
promotion: what a retrain makes the web workers load) or as a slope (the request path).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only
import matplotlib.pyplot as plt

from benchmarks.serving import GIB


@dataclass
class MemorySeries:
    """Readings of ``(seconds since the soak started, {worker pid: resident bytes})``."""

    readings: list[tuple[float, dict[int, int]]] = field(default_factory=list)
    promotions_s: list[float] = field(default_factory=list)
    """When each retrain's candidate was promoted, in seconds since the soak started."""

    def add(self, seconds: float, resident: dict[int, int]) -> None:
        self.readings.append((seconds, resident))

    def pids(self) -> list[int]:
        return sorted({pid for _, resident in self.readings for pid in resident})

    def second_half_growth(self, pid: int) -> float | None:
        """Resident memory at the end over that at the soak's middle (None without readings)."""
        own = [(seconds, resident[pid]) for seconds, resident in self.readings if pid in resident]
        if len(own) < 2:
            return None
        middle = own[-1][0] / 2
        at_middle = next(value for seconds, value in own if seconds >= middle)
        return own[-1][1] / at_middle

    def write(self, out_dir: Path) -> tuple[Path, Path]:
        """The CSV (one row per reading, one column per worker, GB) and the plot."""
        out_dir.mkdir(parents=True, exist_ok=True)
        pids = self.pids()
        table = out_dir / "memory.csv"
        with table.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["seconds", *(f"worker_{pid}_gb" for pid in pids), "promoted"])
            promoted = iter(sorted(self.promotions_s))
            pending = next(promoted, None)
            for seconds, resident in self.readings:
                marks = 0
                while pending is not None and pending <= seconds:
                    marks += 1
                    pending = next(promoted, None)
                values = [f"{resident[pid] / GIB:.4f}" if pid in resident else "" for pid in pids]
                writer.writerow([f"{seconds:.1f}", *values, marks])
        plot = out_dir / "memory.png"
        figure, axis = plt.subplots(figsize=(9, 4.5))
        for pid in pids:
            points = [(s / 60, r[pid] / GIB) for s, r in self.readings if pid in r]
            axis.plot(*zip(*points, strict=True), label=f"worker {pid}")
        for number, seconds in enumerate(self.promotions_s):
            label = "retrain promoted" if number == 0 else None
            axis.axvline(seconds / 60, color="grey", linestyle="--", linewidth=0.8, label=label)
        axis.set_xlabel("minutes since the warm-up")
        axis.set_ylabel("resident memory (GB)")
        axis.set_title("soak: resident memory per web worker")
        axis.legend(loc="lower right")
        figure.tight_layout()
        figure.savefig(plot, dpi=120)
        plt.close(figure)
        return table, plot
