"""The checker end to end on the small world: a whole dataset, and single new triplets."""

from __future__ import annotations

from dataclasses import replace

import pytest

from flywheel.checks.checker import ConsistencyChecker
from flywheel.checks.results import Criterion, summarise
from flywheel.checks.triplets import Embeddings, Triplet
from scanhd.profile import SensorProfile


@pytest.fixture(scope="module")
def checker(
    profile: SensorProfile, small_triplets: tuple[Triplet, ...], small_embeddings: Embeddings
) -> ConsistencyChecker:
    return ConsistencyChecker(profile).fit(small_triplets, small_embeddings)


def test_the_clean_world_reads_true_and_valid_on_every_sample(
    checker: ConsistencyChecker, small_triplets: tuple[Triplet, ...], small_embeddings: Embeddings
) -> None:
    reports = checker.check(small_triplets, small_embeddings)
    assert [report.sample_id for report in reports] == [t.id for t in small_triplets]
    for report in reports:
        assert [result.name for result in report.results] == list(Criterion)
        assert report.result(Criterion.INSTRUCTION).passed
        assert report.result(Criterion.PHYSICAL).passed
        assert not report.result(Criterion.CROSS_VIEW).skipped
    summaries = {summary.name: summary for summary in summarise(reports)}
    assert summaries[Criterion.INSTRUCTION].checked == len(small_triplets)
    assert summaries[Criterion.INSTRUCTION].failed == 0


def test_a_feedback_triplet_without_key_or_slots_is_checked_against_the_reference(
    checker: ConsistencyChecker, small_triplets: tuple[Triplet, ...], small_embeddings: Embeddings
) -> None:
    seen = small_triplets[0]
    feedback = Triplet("feedback-1", seen.instruction, seen.parameters)
    (report,) = checker.check([feedback], small_embeddings.rows([0]))
    assert report.result(Criterion.INSTRUCTION).skipped
    assert (
        report.result(Criterion.CROSS_VIEW).reason == "no key given, so no other views to compare"
    )
    assert report.result(Criterion.PHYSICAL).passed
    label = report.result(Criterion.LABEL_ERROR)
    assert not label.skipped and label.score is not None
    assert report.result(Criterion.KNOWLEDGE).passed


def test_a_feedback_triplet_off_the_profile_fails_physical_and_skips_the_label_check(
    checker: ConsistencyChecker, small_triplets: tuple[Triplet, ...], small_embeddings: Embeddings
) -> None:
    seen = small_triplets[0]
    parameters = {**seen.parameters, "exposure_time": 480}
    (report,) = checker.check(
        [Triplet("feedback-2", seen.instruction, parameters)], small_embeddings.rows([0])
    )
    assert Criterion.PHYSICAL in report.failed
    assert "480 us is not a level" in report.result(Criterion.PHYSICAL).reason
    assert report.result(Criterion.LABEL_ERROR).skipped


def test_a_new_view_of_a_known_key_with_other_parameters_fails_cross_view(
    checker: ConsistencyChecker, small_triplets: tuple[Triplet, ...], small_embeddings: Embeddings
) -> None:
    seen = small_triplets[0]
    level = 60 if seen.parameters["exposure_time"] != 60 else 240
    view = replace(seen, id="feedback-3", parameters={**seen.parameters, "exposure_time": level})
    (report,) = checker.check([view], small_embeddings.rows([0]))
    result = report.result(Criterion.CROSS_VIEW)
    assert not result.passed
    assert f"the other 27 views of key {seen.key}" in result.reason


def test_a_reference_needs_two_keys(
    profile: SensorProfile, small_triplets: tuple[Triplet, ...], small_embeddings: Embeddings
) -> None:
    one_key = [row for row, t in enumerate(small_triplets) if t.key == small_triplets[0].key]
    with pytest.raises(ValueError, match="at least two keys"):
        ConsistencyChecker(profile).fit(
            [small_triplets[row] for row in one_key], small_embeddings.rows(one_key)
        )
