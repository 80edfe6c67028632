import numpy as np
import pytest
import torch

from scanhd.baselines import BASELINES, SEARCH, Features, Method, build_baseline, candidates
from scanhd.baselines.lookup import normalise_instruction
from scanhd.errors import NotFittedError

TEXT_DRIVEN, INTERACTION, IMAGE_DRIVEN = (0, 1), 2, (3, 4)
SEEDED = ("obs_only", "early_fusion", "late_fusion", "torchhd", "hgb_fusion")

# The first test fits every baseline (the module's fixture): over 15 minutes on a 2-core machine
# shared with other work.
pytestmark = pytest.mark.timeout(1800)

# Each text cluster is one inspection target; the instruction wording varies by template only,
# and the variants differ in case and punctuation so that the lookup must normalise them.
TARGETS = ("screen", "solder joints", "handle", "top face", "leads", "cavity")
TEMPLATES = (
    "Scan the {}, closely.",
    "scan the {} closely",
    "Please check the {}!",
    "{} - quick look",
)


def make_features(n: int, seed: int) -> tuple[Features, np.ndarray]:
    """Clustered embeddings: parameters 0-1 follow the instruction, 3-4 the photo, 2 both.

    The photo side also carries a lighting factor that shifts and scales the embedding without
    changing any label, and parameter 2 is ``(image + text) % 3``, which neither modality predicts
    better than chance on its own.
    """
    rng = np.random.default_rng(seed)
    structure = np.random.default_rng(2024)
    image_centres = structure.normal(size=(6, 32))
    text_centres = structure.normal(size=(6, 48))
    wording = 0.3 * structure.normal(size=(len(TEMPLATES), 48))
    lighting_shift = structure.normal(size=(3, 32))
    image_cluster, text_cluster = rng.integers(0, 6, n), rng.integers(0, 6, n)
    lighting, template = rng.integers(0, 3, n), rng.integers(0, len(TEMPLATES), n)
    images = (image_centres[image_cluster] + 0.3 * rng.normal(size=(n, 32))) * (
        1.0 + 0.3 * lighting[:, None]
    ) + lighting_shift[lighting]
    texts = text_centres[text_cluster] + wording[template] + 0.3 * rng.normal(size=(n, 48))
    instructions = tuple(
        TEMPLATES[t].format(TARGETS[c]) for t, c in zip(template, text_cluster, strict=True)
    )
    targets = np.stack(
        [
            text_cluster % 3,
            (text_cluster // 2) % 3,
            (image_cluster + text_cluster) % 3,
            image_cluster % 3,
            (image_cluster // 2) % 3,
        ],
        axis=1,
    ).astype(np.int64)
    features = Features(images.astype(np.float32), texts.astype(np.float32), instructions)
    return features, targets


@pytest.fixture(scope="module")
def train() -> tuple[Features, np.ndarray]:
    return make_features(1200, seed=1)


@pytest.fixture(scope="module")
def test() -> tuple[Features, np.ndarray]:
    return make_features(400, seed=2)


@pytest.fixture(scope="module")
def fitted(train: tuple[Features, np.ndarray]) -> dict[str, Method]:
    return {name: build_baseline(name, seed=0).fit(*train) for name in BASELINES}


@pytest.fixture(scope="module")
def accuracy(fitted: dict[str, Method], test: tuple[Features, np.ndarray]) -> dict[str, np.ndarray]:
    features, targets = test
    return {name: (m.predict(features) == targets).mean(axis=0) for name, m in fitted.items()}


def test_registry_names_match_the_methods() -> None:
    assert set(BASELINES) == {
        "rule_lookup",
        "text_lr",
        "text_knn",
        "obs_only",
        "early_fusion",
        "late_fusion",
        "torchhd",
        "hgb_fusion",
    }
    for name in BASELINES:
        assert build_baseline(name, seed=0).name == name
    with pytest.raises(ValueError, match="unknown baseline"):
        build_baseline("resnet", seed=0)


@pytest.mark.parametrize("name", list(BASELINES))
def test_predictions_are_level_indices_of_shape_n_by_p(
    name: str, fitted: dict[str, Method], test: tuple[Features, np.ndarray]
) -> None:
    predicted = fitted[name].predict(test[0])
    assert predicted.shape == (400, 5)
    assert predicted.dtype == np.int64
    assert predicted.min() >= 0 and predicted.max() <= 2


@pytest.mark.parametrize("name", list(BASELINES))
def test_predict_before_fit_raises_not_fitted(name: str, test: tuple[Features, np.ndarray]) -> None:
    with pytest.raises(NotFittedError, match=name):
        build_baseline(name, seed=0).predict(test[0])


@pytest.mark.parametrize("name", ["rule_lookup", "text_lr", "text_knn"])
def test_instruction_only_methods_learn_the_text_parameters_only(
    name: str, accuracy: dict[str, np.ndarray]
) -> None:
    scores = accuracy[name]
    assert scores[list(TEXT_DRIVEN)].min() > 0.97, scores
    assert scores[list(IMAGE_DRIVEN)].max() < 0.5, scores
    assert scores[INTERACTION] < 0.5, scores


def test_observation_only_learns_the_photo_parameters_through_the_lighting(
    accuracy: dict[str, np.ndarray],
) -> None:
    scores = accuracy["obs_only"]
    assert scores[list(IMAGE_DRIVEN)].min() > 0.95, scores
    assert scores[list(TEXT_DRIVEN)].max() < 0.5, scores


def test_hyperparameters_reach_the_baseline_and_every_searched_one_exists() -> None:
    assert build_baseline("text_lr", seed=0, c=10.0).c == 10.0  # type: ignore[attr-defined]
    assert candidates("rule_lookup") == [{}]
    assert candidates("text_lr") == [{"c": 0.1}, {"c": 1.0}, {"c": 10.0}]
    for name, grid in SEARCH.items():
        for candidate in candidates(name):
            method = build_baseline(name, seed=0, **candidate)
            assert all(getattr(method, key) == value for key, value in candidate.items())
        assert all(len(values) > 1 for values in grid.values())
    with pytest.raises(TypeError):
        build_baseline("text_knn", seed=0, c=1.0)


def test_boosted_trees_learn_the_text_and_photo_parameters(accuracy: dict[str, np.ndarray]) -> None:
    scores = accuracy["hgb_fusion"]
    assert scores[list(TEXT_DRIVEN)].min() > 0.9, scores
    assert scores[list(IMAGE_DRIVEN)].min() > 0.9, scores


def test_early_fusion_learns_every_parameter_including_the_interaction(
    accuracy: dict[str, np.ndarray],
) -> None:
    assert accuracy["early_fusion"].min() > 0.9, accuracy["early_fusion"]


def test_late_fusion_combines_modalities_but_cannot_form_an_interaction(
    accuracy: dict[str, np.ndarray],
) -> None:
    scores = accuracy["late_fusion"]
    assert scores[list(TEXT_DRIVEN + IMAGE_DRIVEN)].min() > 0.95, scores
    assert scores[INTERACTION] < 0.5, scores


def test_torchhd_peer_is_clearly_above_chance_on_every_parameter(
    accuracy: dict[str, np.ndarray],
) -> None:
    assert accuracy["torchhd"].min() > 0.7, accuracy["torchhd"]


def test_rule_lookup_is_exact_on_the_text_parameters_of_seen_instructions(
    fitted: dict[str, Method], test: tuple[Features, np.ndarray]
) -> None:
    features, targets = test
    predicted = fitted["rule_lookup"].predict(features)
    np.testing.assert_array_equal(predicted[:, TEXT_DRIVEN], targets[:, TEXT_DRIVEN])


def test_rule_lookup_normalises_takes_the_mode_and_falls_back_to_the_global_mode() -> None:
    instructions = ("Scan the screen.", "scan  the SCREEN", "scan the screen!", "Check leads")
    targets = np.array([[0, 2, 1], [1, 2, 1], [1, 0, 1], [2, 0, 0]], dtype=np.int64)
    features = Features(np.zeros((4, 2), np.float32), np.zeros((4, 3), np.float32), instructions)
    model = build_baseline("rule_lookup", seed=0).fit(features, targets)
    queries = ("SCAN the screen", "check, leads", "measure the cavity")
    predicted = model.predict(
        Features(np.zeros((3, 2), np.float32), np.zeros((3, 3), np.float32), queries)
    )
    # Screen: modes of its three rows; leads: its single row; unseen: the modes of all four rows.
    np.testing.assert_array_equal(predicted, [[1, 2, 1], [2, 0, 0], [1, 0, 1]])


def test_instruction_normalisation() -> None:
    assert normalise_instruction("  Check the SOLDER-joints,  please!! ") == (
        "check the solder joints please"
    )


def test_missing_levels_keep_their_index(train: tuple[Features, np.ndarray]) -> None:
    """A parameter seen only at levels 0 and 2 must be predicted as 0 or 2, never as 1."""
    features, targets = train
    gapped = targets.copy()
    gapped[:, 0] = np.where(targets[:, 0] == 0, 0, 2)
    expected = gapped[:, 0]
    for name in ("text_lr", "early_fusion", "torchhd"):
        predicted = build_baseline(name, seed=0).fit(features, gapped).predict(features)[:, 0]
        assert set(np.unique(predicted)) <= {0, 2}, name
        assert (predicted == expected).mean() > 0.9, name


@pytest.mark.parametrize("name", SEEDED)
def test_same_seed_same_model_and_global_rng_untouched(
    name: str, train: tuple[Features, np.ndarray], test: tuple[Features, np.ndarray]
) -> None:
    features, targets = train[0].select(np.arange(400)), train[1][:400]
    torch_state, numpy_state = torch.get_rng_state(), np.random.get_state(legacy=False)
    first = build_baseline(name, seed=7).fit(features, targets).predict(test[0])
    second = build_baseline(name, seed=7).fit(features, targets).predict(test[0])
    np.testing.assert_array_equal(first, second)
    assert torch.equal(torch.get_rng_state(), torch_state)
    numpy_after = np.random.get_state(legacy=False)
    assert np.array_equal(numpy_after["state"]["key"], numpy_state["state"]["key"])
    assert numpy_after["state"]["pos"] == numpy_state["state"]["pos"]


def test_the_seed_reaches_the_random_parts(train: tuple[Features, np.ndarray]) -> None:
    features, targets = train[0].select(np.arange(300)), train[1][:300]
    mlp = [build_baseline("early_fusion", seed).fit(features, targets) for seed in (0, 1)]
    weights = [model.heads_.network_[0].weight for model in mlp]  # type: ignore[attr-defined]
    assert not torch.equal(weights[0], weights[1])
    hd = [build_baseline("torchhd", seed).fit(features, targets) for seed in (0, 1)]
    projections = [model.heads_.encoder_.weight for model in hd]  # type: ignore[attr-defined]
    assert not torch.equal(projections[0], projections[1])


@pytest.mark.parametrize("name", list(BASELINES))
def test_fit_starts_from_scratch(name: str, train: tuple[Features, np.ndarray]) -> None:
    features, targets = train[0].select(np.arange(300)), train[1][:300]
    other_features = train[0].select(np.arange(300, 600))
    shuffled = np.random.default_rng(0).permutation(train[1][300:600])
    refitted = build_baseline(name, seed=0).fit(features, targets).fit(other_features, shuffled)
    fresh = build_baseline(name, seed=0).fit(other_features, shuffled)
    np.testing.assert_array_equal(refitted.predict(features), fresh.predict(features))


def test_features_reject_mismatched_lengths() -> None:
    with pytest.raises(ValueError, match="texts"):
        Features(np.zeros((3, 2), np.float32), np.zeros((2, 4), np.float32), ("a", "b", "c"))


def test_fit_rejects_targets_of_the_wrong_shape(train: tuple[Features, np.ndarray]) -> None:
    features, targets = train
    with pytest.raises(ValueError, match="targets"):
        build_baseline("text_lr", seed=0).fit(features, targets[:10])
