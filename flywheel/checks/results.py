"""What a check says about one sample, and the per-criterion summary of a whole run."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from flywheel.checks.margins import ParameterMargin


class Criterion(StrEnum):
    """The named checks of ``C(t, o, s, theta)``; the values are the JSON names."""

    INSTRUCTION = "instruction"
    APPEARANCE = "appearance"
    CROSS_VIEW = "cross_view"
    PHYSICAL = "physical"
    LABEL_ERROR = "label_error"
    KNOWLEDGE = "knowledge"


@dataclass(frozen=True)
class CheckResult:
    """One criterion's verdict on one sample.

    ``cause`` is a short fixed phrase (the same for every sample failing the same way) that the
    summary counts; ``reason`` says what to fix on this sample. A skipped check passes: it had
    nothing to judge (no slots given, an object the knowledge base does not know).
    """

    name: Criterion
    passed: bool
    reason: str
    cause: str
    score: float | None = None
    skipped: bool = False
    margin: ParameterMargin | None = None
    """The model's closest call on the sample (set by the check that scores it with memories)."""

    @classmethod
    def ok(cls, name: Criterion, reason: str, score: float | None = None) -> CheckResult:
        return cls(name, True, reason, "passed", score)

    @classmethod
    def fail(
        cls, name: Criterion, cause: str, reason: str, score: float | None = None
    ) -> CheckResult:
        return cls(name, False, reason, cause, score)

    @classmethod
    def skip(cls, name: Criterion, cause: str, reason: str) -> CheckResult:
        return cls(name, True, reason, cause, None, skipped=True)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "name": self.name.value,
            "passed": self.passed,
            "skipped": self.skipped,
            "cause": self.cause,
            "reason": self.reason,
            "score": self.score,
        }
        if self.margin is not None:
            out["margin"] = self.margin.to_json()
        return out


@dataclass(frozen=True)
class SampleReport:
    """Every criterion's result on one sample, in :class:`Criterion` order."""

    sample_id: str
    results: tuple[CheckResult, ...]

    @property
    def passed(self) -> bool:
        """``C(t, o, s, theta) = 1``: no criterion failed."""
        return all(result.passed for result in self.results)

    @property
    def failed(self) -> tuple[Criterion, ...]:
        return tuple(result.name for result in self.results if not result.passed)

    def result(self, name: Criterion) -> CheckResult:
        for result in self.results:
            if result.name is name:
                return result
        raise KeyError(name)

    def to_json(self) -> dict[str, Any]:
        return {
            "id": self.sample_id,
            "passed": self.passed,
            "checks": [result.to_json() for result in self.results],
        }


@dataclass(frozen=True)
class CriterionSummary:
    """How one criterion went over a run: counts and its most common failure causes."""

    name: Criterion
    checked: int
    """Samples the criterion judged (not skipped)."""
    failed: int
    skipped: int
    causes: tuple[tuple[str, int, str], ...]
    """``(cause, count, one example reason)``, most common first."""

    def to_json(self) -> dict[str, Any]:
        return {
            "checked": self.checked,
            "failed": self.failed,
            "skipped": self.skipped,
            "causes": [
                {"cause": cause, "count": count, "example": example}
                for cause, count, example in self.causes
            ],
        }


def summarise(reports: Sequence[SampleReport], top: int = 5) -> tuple[CriterionSummary, ...]:
    """Per criterion: samples checked, failed and skipped, and the ``top`` failure causes."""
    summaries = []
    for name in Criterion:
        results = [r for report in reports for r in report.results if r.name is name]
        failures = [r for r in results if not r.passed]
        counts = Counter(r.cause for r in failures)
        examples = {r.cause: r.reason for r in reversed(failures)}
        summaries.append(
            CriterionSummary(
                name=name,
                checked=sum(not r.skipped for r in results),
                failed=len(failures),
                skipped=sum(r.skipped for r in results),
                causes=tuple(
                    (cause, count, examples[cause]) for cause, count in counts.most_common(top)
                ),
            )
        )
    return tuple(summaries)


def format_summary(summaries: Iterable[CriterionSummary]) -> str:
    """The summary as a few plain lines per criterion, for a terminal."""
    lines = []
    for summary in summaries:
        lines.append(
            f"{summary.name.value:<12} checked {summary.checked:>6}  failed {summary.failed:>6}"
            f"  skipped {summary.skipped:>6}"
        )
        lines.extend(
            f"    {count:>6} x {cause}: e.g. {example}" for cause, count, example in summary.causes
        )
    return "\n".join(lines)
