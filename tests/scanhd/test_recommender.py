import copy
from dataclasses import replace

import numpy as np
import pytest

from scanhd.errors import NotFittedError
from scanhd.hd.configurations import DEFAULT_UNKNOWN_PENALTY
from scanhd.hd.encoding import BINDINGS, DEFAULT_IMAGE_OFFSET
from scanhd.hyperparameters import Hyperparameters
from scanhd.profile import SensorProfile
from scanhd.recommender import ScanHDRecommender, margin_threshold

from .conftest import Embeddings, make_embeddings


@pytest.fixture(scope="module")
def fitted(profile: SensorProfile, train_set: Embeddings) -> ScanHDRecommender:
    return ScanHDRecommender(
        profile, Hyperparameters(encoding="projection", dim=4096, epochs=10)
    ).fit(train_set.images, train_set.texts, train_set.targets)


@pytest.mark.parametrize(
    ("binding", "unimodal_share", "image_offset"),
    [(b, 0.0, 0.0) for b in BINDINGS] + [("both", 0.5, DEFAULT_IMAGE_OFFSET)],
)
def test_every_binding_learns_all_five_parameters(
    binding: str,
    unimodal_share: float,
    image_offset: float,
    profile: SensorProfile,
    train_set: Embeddings,
    test_set: Embeddings,
) -> None:
    # Each binding alone in its plain form (every memory reading the whole hypervector, as
    # there are no segments to pick), then the default layout: parameter 3 needs both clusters
    # at once, so the bound dimensions must carry the interaction beside the unimodal ones.
    # The Hadamard binding alone reads a one-modality parameter through the other's noise (its
    # kernel is the product of both), so it is held to a lower bar.
    floor = 0.85 if binding == "hadamard" else 0.9
    model = ScanHDRecommender(
        profile,
        Hyperparameters(
            encoding="projection",
            dim=4096,
            binding=binding,  # type: ignore[arg-type]
            unimodal_share=unimodal_share,
            image_offset=image_offset,
            epochs=10,
            readouts="by_driver" if unimodal_share else "whole",
        ),
    )
    model.fit(train_set.images, train_set.texts, train_set.targets)
    accuracy = (model.predict(test_set.images, test_set.texts) == test_set.targets).mean(axis=0)
    assert accuracy.min() > floor, accuracy


def test_modality_ablation_loses_what_the_other_modality_carries(
    profile: SensorProfile, train_set: Embeddings, test_set: Embeddings
) -> None:
    text_only = ScanHDRecommender(
        profile, Hyperparameters(encoding="projection", dim=4096, modalities="text", epochs=10)
    )
    text_only.fit(train_set.images, train_set.texts, train_set.targets)
    accuracy = (text_only.predict(test_set.images, test_set.texts) == test_set.targets).mean(0)
    assert accuracy[0] > 0.9  # parameter 0 follows the text cluster
    assert accuracy[4] < 0.6  # parameter 4 follows the image cluster


def test_recommendation_json_has_scores_margin_and_value(
    profile: SensorProfile, train_set: Embeddings, test_set: Embeddings
) -> None:
    joint = ScanHDRecommender(profile, Hyperparameters(encoding="projection", dim=2048, epochs=3))
    joint.fit(train_set.images, train_set.texts, train_set.targets)
    [recommendation] = joint.recommend(test_set.images[:1], test_set.texts[:1])
    [chosen] = joint.predict(test_set.images[:1], test_set.texts[:1])
    document = recommendation.to_json("v1")
    assert document["model_version"] == "v1"
    assert list(document["parameters"]) == list(profile.names)
    for k, (name, choice) in enumerate(document["parameters"].items()):
        spec = profile.spec(name)
        assert list(choice["scores"]) == list(spec.keys)
        assert choice["value"] == spec.levels[chosen[k]]
        assert choice["margin"] >= 0
    assert isinstance(document["parameters"]["sampling_frequency"]["value"], int)


def test_independent_decoding_reports_each_argmax_and_its_lead(
    profile: SensorProfile, train_set: Embeddings, test_set: Embeddings
) -> None:
    model = ScanHDRecommender(
        profile, Hyperparameters(encoding="projection", dim=2048, epochs=3, unknown_penalty=0.0)
    )
    model.fit(train_set.images, train_set.texts, train_set.targets)
    [recommendation] = model.recommend(test_set.images[:1], test_set.texts[:1])
    for choice in recommendation.to_json("v1")["parameters"].values():
        best = max(choice["scores"], key=choice["scores"].get)
        assert str(choice["value"]) == best
        ordered = sorted(choice["scores"].values())
        assert choice["margin"] == pytest.approx(ordered[-1] - ordered[-2], abs=1e-5)


def test_the_penalty_keeps_answers_to_learned_configurations(
    profile: SensorProfile, train_set: Embeddings
) -> None:
    # The fixtures' labels come from 36 cluster pairs: 36 of the 243 configurations. On noisy
    # queries each parameter's own argmax strays outside them; an infinite penalty never does,
    # and the default one strays less often than no penalty.
    noisy = make_embeddings(600, seed=5, noise=1.5)
    learned = {tuple(row) for row in train_set.targets}
    unknown, scores = [], []
    for penalty in (0.0, DEFAULT_UNKNOWN_PENALTY, float("inf")):
        model = ScanHDRecommender(
            profile,
            Hyperparameters(encoding="projection", dim=2048, epochs=3, unknown_penalty=penalty),
        )
        model.fit(train_set.images, train_set.texts, train_set.targets)
        answers = model.predict(noisy.images, noisy.texts)
        unknown.append(np.mean([tuple(row) not in learned for row in answers]))
        scores.append(model.scores(noisy.images, noisy.texts))
    assert unknown[0] > unknown[1] > unknown[2] == 0
    # The scores are the same; only the decision differs.
    for a, b in zip(scores[0], scores[2], strict=True):
        np.testing.assert_allclose(a, b, atol=1e-6)


def test_unlearning_a_correction_forgets_its_configuration(
    profile: SensorProfile, train_set: Embeddings, test_set: Embeddings
) -> None:
    model = ScanHDRecommender(
        profile, Hyperparameters(encoding="projection", dim=2048, epochs=2)
    ).fit(train_set.images, train_set.texts, train_set.targets)
    new = np.array([[2, 2, 2, 2, 0]], dtype=np.int64)
    assert tuple(new[0]) not in {tuple(row) for row in train_set.targets}
    images, texts = test_set.images[:1], test_set.texts[:1]
    assert model.partial_fit(images, texts, new) is model
    assert tuple(new[0]) in {tuple(row) for row in model.configurations_.configurations_}
    model.unlearn(images, texts, new, model.update_weights_)
    assert tuple(new[0]) not in {tuple(row) for row in model.configurations_.configurations_}


def test_stacked_scores_equal_each_memorys_cosine(
    fitted: ScanHDRecommender, test_set: Embeddings
) -> None:
    hypervectors = fitted.encode(test_set.images[:30], test_set.texts[:30])
    fast = fitted.scores_from_hypervectors(hypervectors)
    for block, memory in zip(fast, fitted.memories_, strict=True):
        np.testing.assert_allclose(block, memory.scores(hypervectors), atol=1e-5)


def test_readouts_follow_the_profile_and_a_changed_profile_is_refused(
    profile: SensorProfile,
    fitted: ScanHDRecommender,
    train_set: Embeddings,
    test_set: Embeddings,
) -> None:
    # The fixture reads by driver, the default (its seven update-weight columns, one per
    # memory view, are checked in test_partial_fit_from_scratch_then_more).
    accuracy = (fitted.predict(test_set.images, test_set.texts) == test_set.targets).mean(axis=0)
    assert accuracy.min() > 0.9, accuracy
    assert [m.readout for m in fitted.memories_] == [
        "instruction",
        "instruction",
        "observation",
        "whole",
        "observation",
    ]
    whole = ScanHDRecommender(
        profile, Hyperparameters(encoding="projection", dim=1024, epochs=0, readouts="whole")
    )
    whole.partial_fit(train_set.images, train_set.texts, train_set.targets)
    assert whole.update_weights_.shape == (len(train_set.targets), 5)
    assert {m.readout for m in whole.memories_} == {"whole"}
    # A profile edited to say the photo decides the sampling frequency would read the saved
    # class hypervectors through other segments than they were trained on.
    edited = replace(
        profile,
        parameters=(
            replace(profile.parameters[0], driven_by="observation"),
            *profile.parameters[1:],
        ),
    )
    reloaded = ScanHDRecommender(edited, fitted.hyperparameters)
    with pytest.raises(ValueError, match="reads its memories as"):
        reloaded.load_state(fitted.state())
    same = ScanHDRecommender(profile, fitted.hyperparameters).load_state(fitted.state())
    np.testing.assert_array_equal(
        same.predict(train_set.images, train_set.texts),
        fitted.predict(train_set.images, train_set.texts),
    )


def test_calibrated_review_flags_uncertain_answers(profile: SensorProfile) -> None:
    # A noisier world than the fixtures', where the joint decoding still makes mistakes.
    train_set, test_set = make_embeddings(100, seed=1, noise=1.0), make_embeddings(500, 2, 1.0)
    noisy = ScanHDRecommender(
        profile, Hyperparameters(encoding="projection", dim=2048, epochs=2)
    ).fit(train_set.images, train_set.texts, train_set.targets)
    thresholds = noisy.calibrate(test_set.images, test_set.texts, test_set.targets, 0.99)
    assert thresholds.shape == (5,)
    flagged = [r.review_recommended for r in noisy.recommend(test_set.images, test_set.texts)]
    predicted = noisy.predict(test_set.images, test_set.texts)
    wrong = (predicted != test_set.targets).any(axis=1)
    flagged_array = np.array(flagged)
    # Some answers clear every threshold, and those are right at the calibrated precision
    # (at most 1% wrong per parameter, so at most 5% over five), while the flagged ones
    # carry the errors.
    assert (~flagged_array).any() and flagged_array.any()
    assert wrong[~flagged_array].mean() <= 0.05
    assert wrong[flagged_array].mean() > max(4 * wrong[~flagged_array].mean(), 0.1)


def test_uncertainty_is_the_largest_shortfall_below_a_threshold(
    fitted: ScanHDRecommender, train_set: Embeddings
) -> None:
    doubtful = copy.deepcopy(fitted)
    [answer] = doubtful.recommend(train_set.images[:1], train_set.texts[:1])
    margins = np.array([choice.margin for choice in answer.parameters.values()])
    doubtful.review_thresholds_ = (np.array([0, 2, 4, 0, 0]) * margins).astype(np.float32)
    [doubted] = doubtful.recommend(train_set.images[:1], train_set.texts[:1])
    assert doubted.review_recommended
    assert doubted.uncertainty == pytest.approx(0.75, abs=1e-4)  # (4m - m) / 4m
    assert not answer.review_recommended and answer.uncertainty == 0.0


def test_a_model_fitted_on_anothers_encoder_answers_as_its_own_fit_would(
    fitted: ScanHDRecommender, train_set: Embeddings, test_set: Embeddings
) -> None:
    # Same hyperparameters and data: fitting its own encoder would draw the same one.
    hyperparameters = fitted.hyperparameters
    own = ScanHDRecommender(fitted.profile, hyperparameters).fit(
        train_set.images, train_set.texts, train_set.targets
    )
    shared = ScanHDRecommender(fitted.profile, hyperparameters).fit_on_encoder_of(
        fitted, train_set.images, train_set.texts, train_set.targets
    )
    assert shared.encoder_ is fitted.encoder_
    assert shared.recommend(test_set.images, test_set.texts) == own.recommend(
        test_set.images, test_set.texts
    )


def test_copied_review_thresholds_flag_what_the_source_flags(fitted: ScanHDRecommender) -> None:
    source = copy.deepcopy(fitted)
    noisy = make_embeddings(300, seed=5, noise=1.5)  # where the model errs, so margins count
    source.calibrate(noisy.images, noisy.texts, noisy.targets)
    retrained = copy.deepcopy(fitted).copy_review_thresholds(source)
    answers = retrained.recommend(noisy.images, noisy.texts)
    assert answers == source.recommend(noisy.images, noisy.texts)
    assert any(answer.review_recommended for answer in answers)
    with pytest.raises(NotFittedError):
        ScanHDRecommender(fitted.profile, fitted.hyperparameters).copy_review_thresholds(source)


def test_margin_threshold_picks_the_smallest_precise_margin() -> None:
    margins = np.array([0.9, 0.8, 0.7, 0.6, 0.5, 0.4], dtype=np.float32)
    correct = np.array([True, True, True, False, True, False])
    assert margin_threshold(margins, correct, 0.75) == pytest.approx(0.5)
    assert margin_threshold(margins, np.ones(6, dtype=bool), 0.99) == 0.0
    assert margin_threshold(margins, np.zeros(6, dtype=bool), 0.5) > 0.9


def test_margin_threshold_flags_no_larger_share_than_is_wrong() -> None:
    margins = np.array([0.9, 0.8, 0.7, 0.6, 0.5, 0.4], dtype=np.float32)
    # 1.0 precision needs 0.7 here (three flagged, two wrong): capped at the two lowest margins.
    correct = np.array([True, True, True, False, True, False])
    assert margin_threshold(margins, correct, 1.0) == pytest.approx(0.6)
    # A margin that says nothing (the one error is the most confident answer) would flag all.
    confidently_wrong = np.array([False, True, True, True, True, True])
    threshold = margin_threshold(margins, confidently_wrong, 0.98)
    assert np.mean(margins < threshold) == pytest.approx(1 / 6)


def test_partial_fit_from_scratch_then_more(
    profile: SensorProfile, train_set: Embeddings, test_set: Embeddings
) -> None:
    model = ScanHDRecommender(profile, Hyperparameters(encoding="projection", dim=4096))
    learned = model.partial_fit(
        train_set.images[:700], train_set.texts[:700], train_set.targets[:700]
    )
    assert learned is model
    assert model.update_weights_.shape == (700, 7)  # a column per memory view
    first = (model.predict(test_set.images, test_set.texts) == test_set.targets).mean()
    model.partial_fit(train_set.images[700:], train_set.texts[700:], train_set.targets[700:])
    second = (model.predict(test_set.images, test_set.texts) == test_set.targets).mean()
    assert second >= first - 0.01


def test_unfitted_and_malformed_targets_are_refused(
    profile: SensorProfile, train_set: Embeddings
) -> None:
    with pytest.raises(NotFittedError, match="not trained"):
        ScanHDRecommender(profile, Hyperparameters()).predict(
            train_set.images[:1], train_set.texts[:1]
        )
    with pytest.raises(ValueError, match="targets must have shape"):
        ScanHDRecommender(profile, Hyperparameters(encoding="projection", dim=256)).fit(
            train_set.images[:10], train_set.texts[:10], train_set.targets[:10, :4]
        )
