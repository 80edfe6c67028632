"""A review item's closest call: the smallest parameter margin of the model's scores, named."""

from __future__ import annotations

from flywheel.checks.margins import ParameterMargin, smallest_margin
from flywheel.review.margins import item_margin
from flywheel.store.models import RecommendationRecord, Sample

SCORES = {
    "exposure_time": {"60": 0.31, "120": 0.30, "240": 0.12},
    "light_intensity": {"low": 0.05, "normal": 0.45, "high": 0.20},
}


def test_the_smallest_margin_is_the_closest_call_with_its_parameter() -> None:
    closest = smallest_margin({name: levels.values() for name, levels in SCORES.items()})
    assert closest == ParameterMargin("exposure_time", 0.01)
    assert smallest_margin({"fixed": [0.9]}) is None


def test_a_live_item_takes_the_recommendations_scores() -> None:
    answer = RecommendationRecord(
        parameters={
            name: {"value": 0, "scores": levels, "margin": 1.0} for name, levels in SCORES.items()
        }
    )
    assert item_margin(None, answer) == ParameterMargin("exposure_time", 0.01)
    assert item_margin(None, None) is None


def test_a_checked_sample_takes_the_margin_its_checks_recorded() -> None:
    checks = [
        {"name": "physical", "passed": True},
        {
            "name": "label_error",
            "passed": True,
            "margin": {"parameter": "cmos_dynamic_range", "margin": 0.004},
        },
    ]
    sample = Sample(checks=checks)
    answer = RecommendationRecord(
        parameters={name: {"scores": levels} for name, levels in SCORES.items()}
    )
    assert item_margin(sample, answer) == ParameterMargin("cmos_dynamic_range", 0.004)
    # Checked before any reference was fitted: no memories' margin, the answer's scores count.
    assert item_margin(Sample(checks=checks[:1]), answer) == ParameterMargin("exposure_time", 0.01)
