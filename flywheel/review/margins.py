"""How sure the model is of what a review item is about: its closest call, parameter named."""

from __future__ import annotations

from flywheel.checks.margins import ParameterMargin, smallest_margin
from flywheel.store.models import RecommendationRecord, Sample


def item_margin(
    sample: Sample | None, recommendation: RecommendationRecord | None
) -> ParameterMargin | None:
    """The smallest parameter margin of the model's scores for an item's sample or answer.

    A checked sample carries the one the checks' memories gave it (on the label-error check);
    a live answer, and a sample checked before a reference was fitted, take the recommendation's
    own scores. ``None`` when neither has scores.
    """
    for result in (sample.checks or []) if sample is not None else []:
        if isinstance(result, dict) and result.get("margin") is not None:
            return ParameterMargin.from_json(result["margin"])
    if recommendation is None:
        return None
    return smallest_margin(
        {
            name: choice["scores"].values()
            for name, choice in recommendation.parameters.items()
            if isinstance(choice, dict) and isinstance(choice.get("scores"), dict)
        }
    )
