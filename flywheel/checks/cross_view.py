"""Check (iii), cross-view stability: the views of one key share theta and the model agrees.

All views of a key carry one instruction and one configuration, so a view whose parameters
differ from the key's majority is named, with what differs. The model's out-of-sample
predictions across the views are compared too: when, for some parameter, no level is predicted
by at least ``min_agreement`` of the views, the views that differ from the most common
prediction are named, as a note that passes. Such a split says the memories are unsure of the
key under its lightings, not that its views disagree, and the checks decide on the views'
evidence pooled (label_error); on a validation world it failed no injected fault and one clean
key, and on the default world one clean key.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from flywheel.checks.results import CheckResult, Criterion
from scanhd.profile import Level

NAME = Criterion.CROSS_VIEW
UNSTABLE = "predictions differ across views"
_NAMED_VIEWS = 6
"""How many differing views a reason lists before it only counts the rest."""


@dataclass(frozen=True)
class View:
    """One view of a key: its parameters as given and what the memories predict for it."""

    id: str
    parameters: Mapping[str, object]
    predicted: Mapping[str, Level]


def check_key(key: str, views: Sequence[View], min_agreement: float) -> dict[str, CheckResult]:
    """The result of every view of ``key``, by view id."""
    if len(views) < 2:
        return {
            view.id: CheckResult.skip(NAME, "single view", f"key {key} has no other view")
            for view in views
        }
    results = _shared_parameters(key, views)
    unstable = _unstable_predictions(key, views, min_agreement)
    for view in views:
        if view.id in results:
            continue
        if unstable is not None:
            results[view.id] = CheckResult(NAME, True, unstable, UNSTABLE)
        else:
            results[view.id] = CheckResult.ok(
                NAME,
                f"all {len(views)} views of key {key} share the parameters and the model's "
                "predictions agree",
            )
    return results


def _shared_parameters(key: str, views: Sequence[View]) -> dict[str, CheckResult]:
    """Failures of the views whose parameters are not the key's majority configuration."""
    encoded = [json.dumps(dict(view.parameters), sort_keys=True, default=str) for view in views]
    counts = Counter(encoded).most_common()
    if len(counts) == 1:
        return {}
    if counts[0][1] == counts[1][1]:
        return {
            view.id: CheckResult.fail(
                NAME,
                "parameters differ across views",
                f"the {len(views)} views of key {key} carry {len(counts)} different "
                "configurations and none is the majority",
            )
            for view in views
        }
    majority = views[encoded.index(counts[0][0])].parameters
    results = {}
    for view, code in zip(views, encoded, strict=True):
        if code == counts[0][0]:
            continue
        differs = [
            f"{name} {view.parameters.get(name)!r} here, {value!r} on the others"
            for name, value in majority.items()
            if view.parameters.get(name) != value
        ]
        differs += [f"{name} given only here" for name in view.parameters if name not in majority]
        results[view.id] = CheckResult.fail(
            NAME,
            "parameters differ across views",
            f"parameters differ from the other {counts[0][1]} views of key {key}: "
            + "; ".join(differs),
        )
    return results


def _unstable_predictions(key: str, views: Sequence[View], min_agreement: float) -> str | None:
    """Why the key's predictions are unstable, or ``None`` when every parameter agrees."""
    for name in views[0].predicted:
        counts = Counter(view.predicted[name] for view in views)
        common, count = counts.most_common(1)[0]
        if count >= min_agreement * len(views):
            continue
        split = ", ".join(f"{level!r} on {n}" for level, n in counts.most_common())
        differing = [view.id for view in views if view.predicted[name] != common]
        named = ", ".join(differing[:_NAMED_VIEWS])
        more = len(differing) - _NAMED_VIEWS
        return (
            f"the model's {name} splits across the {len(views)} views of key {key} ({split}); "
            f"views away from {common!r}: {named}" + (f" and {more} more" if more > 0 else "")
        )
    return None
