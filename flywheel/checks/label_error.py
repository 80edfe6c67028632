"""Check (v), likely label error: out-of-sample memories that confidently disagree.

Candidates and their ranking are confident learning's (see :mod:`flywheel.checks.confident`),
on probabilities pooled over the views of a key that share a configuration, since the label
belongs to the key. On unseen keys of the default world the memories (lite encoder) are right
only about 70% of the time per parameter, and about two thirds of the clean keys are
candidates, so a candidate alone is weak evidence: the check fails a sample only when the
level that disagrees also has at least ``min_confidence`` probability (0.9 keeps the clean
world's false alarms near 3%; 0.8 gave 9%). Every other candidate passes with its rank in the
reason, so a reviewer can still work down the ranking.

The memories cannot know a region's surface from a photo of the whole object unless they saw
that object's region in another key, so on a combination seen nowhere else they disagree with a
correct label at over 90% (four clean keys of the default world, seven of a validation world).
The canonical rules, applied to the object the instruction names or the recogniser is sure of,
are the stronger witness: when they give exactly the label, a confident disagreement passes as
a possible issue (:func:`yield_to_rules`). On the validation world this kept no clean key
failing and lost no injected fault (the wrong parameters it failed, knowledge failed too).
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from dataclasses import replace

import numpy as np

from flywheel.checks.confident import Probabilities, confident_levels, normalised_margin
from flywheel.checks.results import CheckResult, Criterion
from scanhd.arrays import BoolArray, Float64Array, IntArray
from scanhd.profile import SensorProfile

NAME = Criterion.LABEL_ERROR
CONFIDENT = "held-out memories confidently disagree"
POSSIBLE = "possible label issue"
"""The causes of the ranked candidates: failing ones, and those that pass with their rank."""


def check_label_errors(
    profile: SensorProfile,
    probabilities: Sequence[Probabilities],
    labels: IntArray,
    thresholds: Sequence[Float64Array],
    groups: Sequence[Hashable],
    min_confidence: float,
) -> list[CheckResult]:
    """One result per row.

    ``probabilities``: per parameter ``(n, k_p)`` out-of-sample probabilities (pooled);
    ``labels``: ``(n, P)`` level indices, -1 where the value is not a level (those rows are
    skipped); ``thresholds``: per parameter ``(k_p,)`` mean self-confidences of the reference.
    """
    n = len(labels)
    valid = np.asarray((labels >= 0).all(axis=1), dtype=np.bool_)
    safe = np.where(labels >= 0, labels, 0)
    suggested = np.stack(
        [confident_levels(block, t) for block, t in zip(probabilities, thresholds, strict=True)],
        axis=1,
    )
    margins = np.stack(
        [normalised_margin(block, safe[:, k]) for k, block in enumerate(probabilities)], axis=1
    )
    candidate: BoolArray = valid[:, None] & (suggested >= 0) & (suggested != safe)
    rows = np.arange(n)
    support = np.stack(
        [block[rows, np.maximum(suggested[:, k], 0)] for k, block in enumerate(probabilities)],
        axis=1,
    )
    confident: BoolArray = candidate & (support >= min_confidence)
    score = np.where(candidate, margins, np.inf).min(axis=1)
    ranks, ranked = _ranks(score, np.asarray(candidate.any(axis=1), dtype=np.bool_), groups)
    results = []
    for row in range(n):
        if not valid[row]:
            results.append(
                CheckResult.skip(
                    NAME, "no label to judge", "the parameters are not levels (see physical)"
                )
            )
            continue
        if not candidate[row].any():
            results.append(
                CheckResult.ok(
                    NAME,
                    "memories trained without this key agree with the label",
                    float(margins[row].min()),
                )
            )
            continue
        parts = [
            _disagreement(
                profile, probabilities, row, int(k), int(safe[row, k]), int(suggested[row, k])
            )
            for k in np.flatnonzero(candidate[row])
        ]
        rank = f"label-issue rank {ranks[row]} of {ranked}"
        if confident[row].any():
            results.append(
                CheckResult.fail(
                    NAME,
                    CONFIDENT,
                    f"{'; '.join(parts)}; {rank}",
                    float(score[row]),
                )
            )
        else:
            results.append(
                CheckResult(
                    NAME,
                    True,
                    f"below the {min_confidence:.0%} needed to fail: {'; '.join(parts)}; {rank}",
                    POSSIBLE,
                    float(score[row]),
                )
            )
    return results


def yield_to_rules(result: CheckResult, rules: CheckResult) -> CheckResult:
    """``result`` passed as a possible issue when it failed; ``rules`` is the knowledge check's
    pass on the same sample, judged by the object named or recognised with confidence."""
    if result.passed:
        return result
    return replace(
        result,
        passed=True,
        cause=POSSIBLE,
        reason=f"the label is {rules.reason}, which outweighs the memories: {result.reason}",
    )


def _disagreement(
    profile: SensorProfile,
    probabilities: Sequence[Probabilities],
    row: int,
    k: int,
    label: int,
    suggested: int,
) -> str:
    spec = profile.parameters[k]
    block = probabilities[k]
    return (
        f"{spec.name} is labelled {spec.levels[label]!r} but memories trained without this "
        f"key give {spec.levels[suggested]!r} ({block[row, suggested]:.0%}; "
        f"the label {block[row, label]:.0%})"
    )


def _ranks(
    score: Float64Array, is_candidate: BoolArray, groups: Sequence[Hashable]
) -> tuple[IntArray, int]:
    """Rank of every candidate row's group by score (1 = likeliest error) and group count.

    Rows of one group share their pooled probabilities, so they share one rank.
    """
    best: dict[Hashable, float] = {}
    for row in map(int, np.flatnonzero(is_candidate)):
        best[groups[row]] = min(best.get(groups[row], np.inf), float(score[row]))
    order = sorted(best, key=lambda group: best[group])
    rank_of = {group: position + 1 for position, group in enumerate(order)}
    ranks = np.array([rank_of.get(group, 0) for group in groups], dtype=np.int64)
    return ranks, len(order)
