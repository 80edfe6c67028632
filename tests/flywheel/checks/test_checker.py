"""The checker end to end on the small world: a whole dataset, and single new triplets."""

from __future__ import annotations

import pickle
from dataclasses import replace

import numpy as np
import pytest

from flywheel.checks.checker import ConsistencyChecker
from flywheel.checks.results import Criterion, summarise
from flywheel.checks.triplets import Embeddings, Triplet
from scanhd.profile import SensorProfile
from tests.flywheel.checks.conftest import CANONICAL, SOLDER_SLOTS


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


def _key_seen_as(
    objects: list[str],
    parameters: dict[str, object],
    small_triplets: tuple[Triplet, ...],
    small_embeddings: Embeddings,
) -> tuple[list[Triplet], Embeddings]:
    """A new key asking for the solder joints (pcb_green's, canonical ``parameters``) whose 27
    views are photos of ``objects`` in turn: each view plainly shows one of them."""
    rows_of = {
        name: [row for row, t in enumerate(small_triplets) if t.object == name] for name in objects
    }
    rows = [rows_of[objects[view % len(objects)]][view // len(objects)] for view in range(27)]
    views = [
        Triplet(f"new-{view}", "check the solder joints up close", parameters, SOLDER_SLOTS, "new")
        for view in range(27)
    ]
    return views, small_embeddings.rows(rows)


def test_a_key_the_recogniser_is_not_confident_about_gets_a_note_not_a_failure(
    checker: ConsistencyChecker, small_triplets: tuple[Triplet, ...], small_embeddings: Embeddings
) -> None:
    # Every view is recognised on its own, but as a caliper or a screwdriver by turns: pooled
    # over the key, neither object holds the belief the object checks need to judge by it.
    views, embeddings = _key_seen_as(
        ["caliper_aluminium", "screwdriver_steel"], CANONICAL, small_triplets, small_embeddings
    )
    for report in checker.check(views, embeddings):
        appearance = report.result(Criterion.APPEARANCE)
        assert appearance.passed and appearance.skipped
        assert appearance.cause == "object not recognised with confidence"
        assert "caliper_aluminium" in appearance.reason and "screwdriver_steel" in appearance.reason
        knowledge = report.result(Criterion.KNOWLEDGE)
        assert knowledge.passed
        assert "(object not recognised with confidence" in knowledge.reason


def test_a_wrong_label_is_still_caught_with_or_without_a_confident_recognition(
    checker: ConsistencyChecker, small_triplets: tuple[Triplet, ...], small_embeddings: Embeddings
) -> None:
    seen_as_caliper, embeddings = _key_seen_as(
        ["caliper_aluminium"], CANONICAL, small_triplets, small_embeddings
    )
    for report in checker.check(seen_as_caliper, embeddings):
        appearance = report.result(Criterion.APPEARANCE)
        assert not appearance.passed and appearance.cause == "target not on the object seen"
    # Parameters canonical for no object that has solder joints fail without any recognition.
    wrong = {**CANONICAL, "exposure_time": 240, "light_intensity": "high"}
    not_sure, embeddings = _key_seen_as(
        ["caliper_aluminium", "screwdriver_steel"], wrong, small_triplets, small_embeddings
    )
    for report in checker.check(not_sure, embeddings):
        knowledge = report.result(Criterion.KNOWLEDGE)
        assert not knowledge.passed
        assert knowledge.cause == "parameters fit no object with the target"
        assert "exposure_time is 240 but the rules give 120" in knowledge.reason


def test_memories_that_disagree_with_what_the_rules_give_the_named_object_are_a_note(
    checker: ConsistencyChecker, small_triplets: tuple[Triplet, ...], small_embeddings: Embeddings
) -> None:
    # Photos of the heat sink, which is scanned nothing like the green PCB's solder joints: the
    # memories confidently give other parameters than the label.
    unnamed, embeddings = _key_seen_as(
        ["gpu_heatsink"], CANONICAL, small_triplets, small_embeddings
    )
    for report in checker.check(unnamed, embeddings):
        label = report.result(Criterion.LABEL_ERROR)
        assert not label.passed and label.cause == "held-out memories confidently disagree"
    # Once the instruction names the object, the rules give exactly this label for it.
    named = [
        replace(view, instruction="check the solder joints of the green PCB up close")
        for view in unnamed
    ]
    for report in checker.check(named, embeddings):
        assert report.result(Criterion.KNOWLEDGE).passed
        label = report.result(Criterion.LABEL_ERROR)
        assert label.passed and label.cause == "possible label issue"
        assert label.reason.startswith(
            "the label is canonical for local_detail (fine, local) on 'solder joints' on "
            "pcb_green, which outweighs the memories: "
        )
        assert "sampling_frequency is labelled 1000 but memories" in label.reason


def test_every_report_names_the_memories_closest_call(
    checker: ConsistencyChecker,
    profile: SensorProfile,
    small_triplets: tuple[Triplet, ...],
    small_embeddings: Embeddings,
) -> None:
    names = {spec.name for spec in profile.parameters}
    (report,) = checker.check([replace(small_triplets[0], id="new")], small_embeddings.rows([0]))
    closest = report.result(Criterion.LABEL_ERROR).margin
    assert closest is not None and closest.parameter in names and closest.margin >= 0
    recorded = report.to_json()["checks"][list(Criterion).index(Criterion.LABEL_ERROR)]
    assert recorded["margin"] == {"parameter": closest.parameter, "margin": closest.margin}


def test_a_stored_reference_holds_each_distinct_instruction_embedding_once(
    checker: ConsistencyChecker, small_triplets: tuple[Triplet, ...], small_embeddings: Embeddings
) -> None:
    # Instructions repeat: one copy per sample was 44 of the default world's 100 MB reference,
    # loaded by every web worker after every retrain.
    stored = pickle.loads(pickle.dumps(checker, protocol=pickle.HIGHEST_PROTOCOL))
    texts = stored.reference_texts()
    distinct = {triplet.instruction for triplet in small_triplets}
    assert texts.keys() == distinct and len(distinct) < len(small_triplets) / 10
    held = {id(array.base): array.base for array in texts.values()}
    assert (
        sum(base.nbytes for base in held.values())
        == len(distinct) * texts[small_triplets[0].instruction].nbytes
    )
    for row, triplet in enumerate(small_triplets):
        assert np.array_equal(texts[triplet.instruction], small_embeddings.texts[row])


def test_a_reference_stored_with_a_text_row_per_sample_checks_as_before(
    profile: SensorProfile, small_triplets: tuple[Triplet, ...], small_embeddings: Embeddings
) -> None:
    # References stored before the distinct rows keep working until the next fit replaces them.
    checker = ConsistencyChecker(profile).fit(small_triplets, small_embeddings).fit_whole()
    earlier = ConsistencyChecker.__new__(ConsistencyChecker)
    layout = dict(vars(checker))
    for name in ("_images", "_distinct_texts", "_text_of_row"):
        del layout[name]
    earlier.__dict__.update(layout, _embeddings=small_embeddings)
    loaded = pickle.loads(pickle.dumps(earlier, protocol=pickle.HIGHEST_PROTOCOL))
    seen = small_triplets[0]
    batch = [*small_triplets[:5], Triplet("feedback-9", seen.instruction, seen.parameters)]
    rows = small_embeddings.rows([0, 1, 2, 3, 4, 0])
    assert loaded.check(batch, rows) == checker.check(batch, rows)
    assert loaded.reference_texts().keys() == checker.reference_texts().keys()
