"""A whole dataset through the checker: read, embed (cached), fit on itself, check, report."""

from __future__ import annotations

import json
import os
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flywheel.checks.checker import CheckerConfig, ConsistencyChecker
from flywheel.checks.label_error import CONFIDENT, POSSIBLE
from flywheel.checks.results import Criterion, CriterionSummary, SampleReport, summarise
from flywheel.checks.triplets import embed_triplets, read_triplets
from scanhd.dataset import MANIFEST
from scanhd.encoders.cache import EmbeddingCache
from scanhd.errors import DatasetError
from scanhd.profile import SensorProfile


@dataclass(frozen=True)
class DatasetCheck:
    """The outcome of checking one data directory."""

    directory: Path
    reports: tuple[SampleReport, ...]
    summaries: tuple[CriterionSummary, ...]
    seconds: float

    def to_json(self) -> dict[str, Any]:
        """The report file: summary per criterion, ranked label issues, every sample."""
        return {
            "data": str(self.directory),
            "samples": len(self.reports),
            "failed": sum(not report.passed for report in self.reports),
            "seconds": round(self.seconds, 2),
            "summary": {summary.name.value: summary.to_json() for summary in self.summaries},
            "label_issues": label_issue_ranking(self.reports),
            "reports": [report.to_json() for report in self.reports],
        }


def check_dataset(
    directory: str | Path,
    profile: SensorProfile,
    cache: EmbeddingCache,
    config: CheckerConfig | None = None,
    *,
    progress: bool = False,
) -> DatasetCheck:
    """Check every sample of ``directory`` against the rest of it (k-fold by key)."""
    started = time.perf_counter()
    root = Path(directory)
    triplets = read_triplets(root)
    embeddings = embed_triplets(triplets, cache, str(root / MANIFEST), progress=progress)
    try:
        checker = ConsistencyChecker(profile, config).fit(triplets, embeddings)
    except ValueError as exc:
        raise DatasetError(str(root / MANIFEST), str(exc)) from exc
    reports = tuple(checker.check(triplets, embeddings))
    return DatasetCheck(root, reports, summarise(reports), time.perf_counter() - started)


def label_issue_ranking(reports: Sequence[SampleReport]) -> list[dict[str, Any]]:
    """Label-issue candidates, likeliest first: ``{id, score, failed}`` per sample."""
    ranked = []
    for report in reports:
        result = report.result(Criterion.LABEL_ERROR)
        if result.cause in (CONFIDENT, POSSIBLE) and result.score is not None:
            ranked.append(
                {"id": report.sample_id, "score": result.score, "failed": not result.passed}
            )
    return sorted(ranked, key=lambda item: item["score"])


def write_report(path: Path, check: DatasetCheck) -> None:
    """Write the JSON report to ``path`` through a temporary file, so it is whole or absent."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            json.dump(check.to_json(), stream, indent=1)
            stream.write("\n")
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
