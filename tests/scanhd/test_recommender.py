import numpy as np
import pytest

from scanhd.errors import NotFittedError
from scanhd.hd.encoding import BINDINGS, DEFAULT_IMAGE_OFFSET
from scanhd.profile import SensorProfile
from scanhd.recommender import ScanHDRecommender, margin_threshold

from .conftest import Embeddings


@pytest.fixture(scope="module")
def fitted(profile: SensorProfile, train_set: Embeddings) -> ScanHDRecommender:
    return ScanHDRecommender(profile, dim=4096, epochs=10).fit(
        train_set.images, train_set.texts, train_set.targets
    )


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
    # Each binding alone in its plain form, then the default layout: parameters 2 and 3 need
    # both clusters at once, so the bound dimensions must carry the interaction beside the
    # unimodal ones. The Hadamard binding alone reads a one-modality parameter through the
    # other's noise (its kernel is the product of both), so it is held to a lower bar. (The
    # photo offsets mute the photo in a bundle: alone, the bundle with offsets gets the sum of
    # the two clusters right only about 70% of the time here.)
    floor = 0.85 if binding == "hadamard" else 0.9
    model = ScanHDRecommender(
        profile,
        dim=4096,
        binding=binding,  # type: ignore[arg-type]
        unimodal_share=unimodal_share,
        image_offset=image_offset,
        epochs=10,
    )
    model.fit(train_set.images, train_set.texts, train_set.targets)
    accuracy = (model.predict(test_set.images, test_set.texts) == test_set.targets).mean(axis=0)
    assert accuracy.min() > floor, accuracy


def test_modality_ablation_loses_what_the_other_modality_carries(
    profile: SensorProfile, train_set: Embeddings, test_set: Embeddings
) -> None:
    text_only = ScanHDRecommender(profile, dim=4096, modalities="text", epochs=10)
    text_only.fit(train_set.images, train_set.texts, train_set.targets)
    accuracy = (text_only.predict(test_set.images, test_set.texts) == test_set.targets).mean(0)
    assert accuracy[0] > 0.9  # parameter 0 follows the text cluster
    assert accuracy[4] < 0.6  # parameter 4 follows the image cluster


def test_recommendation_json_has_scores_margin_and_value(
    fitted: ScanHDRecommender, profile: SensorProfile, test_set: Embeddings
) -> None:
    [recommendation] = fitted.recommend(test_set.images[:1], test_set.texts[:1])
    document = recommendation.to_json("v1")
    assert document["model_version"] == "v1"
    assert list(document["parameters"]) == list(profile.names)
    for name, choice in document["parameters"].items():
        spec = profile.spec(name)
        assert list(choice["scores"]) == list(spec.keys)
        best = max(choice["scores"], key=choice["scores"].get)
        assert str(choice["value"]) == best
        ordered = sorted(choice["scores"].values())
        assert choice["margin"] == pytest.approx(ordered[-1] - ordered[-2], abs=1e-5)
    assert isinstance(document["parameters"]["sampling_frequency"]["value"], int)


def test_stacked_scores_equal_each_memorys_cosine(
    fitted: ScanHDRecommender, test_set: Embeddings
) -> None:
    hypervectors = fitted.encode(test_set.images[:30], test_set.texts[:30])
    fast = fitted.scores_from_hypervectors(hypervectors)
    for block, memory in zip(fast, fitted.memories_, strict=True):
        np.testing.assert_allclose(block, memory.scores(hypervectors), atol=1e-5)


def test_calibrated_review_flags_uncertain_answers(
    profile: SensorProfile, train_set: Embeddings, test_set: Embeddings
) -> None:
    noisy = ScanHDRecommender(profile, dim=2048, epochs=2).fit(
        train_set.images[:100], train_set.texts[:100], train_set.targets[:100]
    )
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


def test_margin_threshold_picks_the_smallest_precise_margin() -> None:
    margins = np.array([0.9, 0.8, 0.7, 0.6, 0.5, 0.4], dtype=np.float32)
    correct = np.array([True, True, True, False, True, False])
    assert margin_threshold(margins, correct, 1.0) == pytest.approx(0.7)
    assert margin_threshold(margins, np.ones(6, dtype=bool), 0.99) == 0.0
    assert margin_threshold(margins, np.zeros(6, dtype=bool), 0.5) > 0.9


def test_partial_fit_from_scratch_then_more(
    profile: SensorProfile, train_set: Embeddings, test_set: Embeddings
) -> None:
    model = ScanHDRecommender(profile, dim=4096)
    weights = model.partial_fit(
        train_set.images[:700], train_set.texts[:700], train_set.targets[:700]
    )
    assert weights.shape == (700, 5)
    first = (model.predict(test_set.images, test_set.texts) == test_set.targets).mean()
    model.partial_fit(train_set.images[700:], train_set.texts[700:], train_set.targets[700:])
    second = (model.predict(test_set.images, test_set.texts) == test_set.targets).mean()
    assert second >= first - 0.01


def test_unfitted_and_malformed_targets_are_refused(
    profile: SensorProfile, train_set: Embeddings
) -> None:
    with pytest.raises(NotFittedError, match="not trained"):
        ScanHDRecommender(profile).predict(train_set.images[:1], train_set.texts[:1])
    with pytest.raises(ValueError, match="targets must have shape"):
        ScanHDRecommender(profile, dim=256).fit(
            train_set.images[:10], train_set.texts[:10], train_set.targets[:10, :4]
        )
