"""The proof of issue 5 on the default world: injected faults are caught, clean samples pass.

The default world (192 keys, 5,184 samples) is generated and embedded once per test session
under a temporary data directory, as ``make serve`` does under its own; the embedding cache then
makes the second checker run take well under a minute. Sixteen keys of each key-level
fault (432 samples; 16 single views for the odd-view kind) and 60 out-of-profile samples are
injected, so one missed key of a kind would read 93.8% and fail the 95% bar.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flywheel.checks.checker import ConsistencyChecker
from flywheel.checks.faults import FaultKind, inject_faults
from flywheel.checks.results import Criterion, SampleReport
from flywheel.checks.triplets import embed_triplets, read_triplets
from flywheel.synth.world import default_world
from scanhd.encoders import LiteEncoder
from scanhd.encoders.cache import EmbeddingCache
from scanhd.profile import SensorProfile

DESIGNED_FOR = {
    FaultKind.WRONG_PARAMETERS: (Criterion.KNOWLEDGE,),
    FaultKind.CONTRADICTING_INSTRUCTION: (Criterion.INSTRUCTION,),
    FaultKind.FOREIGN_TARGET: (Criterion.APPEARANCE, Criterion.KNOWLEDGE),
    FaultKind.OUT_OF_PROFILE: (Criterion.PHYSICAL,),
    FaultKind.ODD_VIEW: (Criterion.CROSS_VIEW,),
}
"""The criteria built to catch each kind of fault. A foreign target is appearance's when the
object is recognised with confidence; otherwise knowledge's, since no object that has the
target is scanned with the parameters of the object's own region."""

RENDER_AND_EMBED_TIMEOUT_S = 3600
"""The first proof renders and embeds 5,184 photos (over 15 minutes on a busy 2-core machine)."""


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A data directory shared by both proofs, so the world is rendered and embedded once."""
    return tmp_path_factory.mktemp("proof-data")


def _run(
    data_dir: Path, profile: SensorProfile, seed: int | None
) -> tuple[list[SampleReport], dict[str, FaultKind]]:
    world = default_world(data_dir)
    triplets = read_triplets(world)
    faults: dict[str, FaultKind] = {}
    if seed is not None:
        injection = inject_faults(triplets, profile, seed, keys_per_kind=16, out_of_profile=60)
        triplets, faults = injection.triplets, dict(injection.faults)
    cache = EmbeddingCache(data_dir / "embeddings", LiteEncoder())
    embeddings = embed_triplets(triplets, cache, str(world))
    checker = ConsistencyChecker(profile).fit(triplets, embeddings)
    return checker.check(triplets, embeddings), faults


def _rate(reports: list[SampleReport], criterion: Criterion) -> float:
    return float(np.mean([not report.result(criterion).passed for report in reports]))


def _table(
    reports: list[SampleReport], faults: dict[str, FaultKind]
) -> dict[str, dict[str, float]]:
    """Share of samples each criterion fails, per fault kind (and ``clean``)."""
    groups: dict[str, list[SampleReport]] = {}
    for report in reports:
        kind = faults.get(report.sample_id)
        groups.setdefault(kind.value if kind else "clean", []).append(report)
    table = {kind: {c.value: _rate(rows, c) for c in Criterion} for kind, rows in groups.items()}
    for kind, row in table.items():
        print(
            f"{kind:<26} n={len(groups[kind]):<5}",
            "  ".join(f"{k} {v:.3f}" for k, v in row.items()),
        )
    return table


@pytest.mark.slow
@pytest.mark.timeout(RENDER_AND_EMBED_TIMEOUT_S)
def test_injected_faults_are_caught_with_few_false_alarms(
    data_dir: Path, profile: SensorProfile
) -> None:
    reports, faults = _run(data_dir, profile, seed=1)
    table = _table(reports, faults)
    for kind, criteria in DESIGNED_FOR.items():
        faulty = [report for report in reports if faults.get(report.sample_id) is kind]
        caught = np.mean([any(c in report.failed for c in criteria) for report in faulty])
        assert caught >= 0.95, (kind, table[kind.value])
    for criterion in Criterion:
        assert table["clean"][criterion.value] <= 0.05, (criterion, table["clean"])


@pytest.mark.slow
@pytest.mark.timeout(RENDER_AND_EMBED_TIMEOUT_S)
def test_the_clean_default_world_raises_few_false_alarms(
    data_dir: Path, profile: SensorProfile
) -> None:
    reports, _ = _run(data_dir, profile, seed=None)
    table = _table(reports, {})
    for criterion in Criterion:
        assert table["clean"][criterion.value] <= 0.05, (criterion, table["clean"])
    assert table["clean"][Criterion.INSTRUCTION.value] == 0.0
    assert table["clean"][Criterion.PHYSICAL.value] == 0.0
