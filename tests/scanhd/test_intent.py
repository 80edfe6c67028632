import numpy as np
import pytest
from sklearn.linear_model import LogisticRegression

from scanhd.errors import NotFittedError
from scanhd.hd.slots import SlotEncoder
from scanhd.hyperparameters import Hyperparameters
from scanhd.intent.annotations import Annotations
from scanhd.intent.encoder import IntentEncoder
from scanhd.intent.readers import FIELDS, IntentReader, _as_linear
from scanhd.profile import SensorProfile
from scanhd.recommender import ScanHDRecommender
from scanhd.splits import key_split

from .intent_world import COVERAGES, REGIONS, IntentWorld, make_intent_world


@pytest.fixture(scope="module")
def world(intent_world: IntentWorld) -> IntentWorld:
    return intent_world


@pytest.fixture(scope="module")
def sides(world: IntentWorld) -> tuple[np.ndarray, np.ndarray]:
    return key_split(world.keys, 0.3, seed=0)


@pytest.fixture(scope="module")
def reader(world: IntentWorld, sides: tuple[np.ndarray, np.ndarray]) -> IntentReader:
    train = sides[0]
    return IntentReader().fit(
        world.images[train], world.texts[train], world.annotations.select(train)
    )


def test_reader_reads_each_slot_object_surface_and_size_of_unseen_keys(
    world: IntentWorld, sides: tuple[np.ndarray, np.ndarray], reader: IntentReader
) -> None:
    test = sides[1]
    read = reader.read(world.images[test], world.texts[test])
    truth = world.annotations.select(test)
    expected = {
        **truth.slots,
        "object": truth.objects,
        "surface": truth.surfaces,
        "size": truth.sizes,
    }
    for name in FIELDS:
        vocabulary = reader.vocabularies_[name]
        chosen = [vocabulary[i] for i in read[name].argmax(axis=1)]
        assert np.mean(np.array(chosen) == np.array(expected[name])) > 0.95, name
        np.testing.assert_allclose(read[name].sum(axis=1), 1.0, rtol=1e-5)


def test_a_region_seen_on_one_key_is_read_by_its_phrase(world: IntentWorld) -> None:
    # Every key but one of region "port" is left out of training: the regression has one
    # instruction of it, the phrase match recognises it wherever it is said.
    regions = np.array(world.annotations.slots["target"])
    keys = np.array(world.keys)
    first_port_key = keys[regions == "port"][0]
    train = np.flatnonzero((regions != "port") | (keys == first_port_key))
    test = np.flatnonzero((regions == "port") & (keys != first_port_key))
    with_phrases = IntentReader().fit(
        world.images[train], world.texts[train], world.annotations.select(train)
    )
    no_phrases = IntentReader(phrase_weight=0.0).fit(
        world.images[train], world.texts[train], world.annotations.select(train)
    )

    def belief(reader: IntentReader) -> float:
        column = reader.vocabularies_["target"].index("port")
        read = reader.read(world.images[test], world.texts[test])["target"]
        return float(read[:, column].mean())

    assert belief(with_phrases) > 0.95
    assert belief(no_phrases) < belief(with_phrases)


def test_unseen_pair_takes_the_regions_or_the_objects_surface() -> None:
    # "rim" seen only on alpha is a region of its own (shiny); "whole" seen on two objects
    # with their two surfaces is generic, so on an unseen object it takes that object's.
    annotations = Annotations(
        {
            "coverage": ["local"] * 4,
            "detail": ["fine"] * 4,
            "target": ["rim", "whole", "whole", "face"],
        },
        ["alpha", "alpha", "beta", "beta"],
        ["shiny", "matte", "dark", "dark"],
    )
    rng = np.random.default_rng(0)
    reader = IntentReader().fit(
        rng.normal(size=(4, 5)).astype(np.float32),
        rng.normal(size=(4, 6)).astype(np.float32),
        annotations,
    )
    table, surfaces = reader.surface_table_, reader.vocabularies_["surface"]
    targets, objects = reader.vocabularies_["target"], reader.vocabularies_["object"]
    beta_rim = table[targets.index("rim"), objects.index("beta")]
    assert surfaces[int(beta_rim.argmax())] == "shiny"
    alpha_face = table[targets.index("face"), objects.index("alpha")]
    assert surfaces[int(alpha_face.argmax())] == "dark"  # "face" is seen on beta only
    np.testing.assert_allclose(table.sum(axis=2), 1.0, rtol=1e-6)


def test_a_region_only_one_object_has_tells_the_object_the_photo_leaves_open(
    world: IntentWorld,
) -> None:
    # "rim" is trained on alpha only, "whole" on every object. A photo between alpha's and
    # beta's that the photo reader reads as either is, with "rim" named, alpha's: only it has one.
    regions, objects = (
        np.array(world.annotations.slots["target"]),
        np.array(world.annotations.objects),
    )
    train = np.flatnonzero((regions != "rim") | (objects == "alpha"))
    reader = IntentReader().fit(
        world.images[train], world.texts[train], world.annotations.select(train)
    )
    alpha_photo = world.images[objects == "alpha"].mean(axis=0)
    beta_photo = world.images[objects == "beta"].mean(axis=0)
    column = reader.vocabularies_["object"].index("alpha")

    def photo_alone(t: float) -> float:
        photo = ((1 - t) * alpha_photo + t * beta_photo).astype(np.float32)
        return float(reader.read_images(photo[None])[0, column])

    low_t, high_t = 0.0, 1.0  # alpha's belief falls from about 1 to about 0 on the way
    for _ in range(60):
        middle = (low_t + high_t) / 2
        low_t, high_t = (middle, high_t) if photo_alone(middle) > 0.5 else (low_t, middle)
    halfway = (1 - low_t) * alpha_photo + low_t * beta_photo
    assert abs(reader.read_images(halfway[None].astype(np.float32))[0, column] - 0.5) < 0.1
    # Instructions training has not seen (another draw of the wording noise).
    fresh = make_intent_world(views=1, seed=5)
    fresh_regions = np.array(fresh.annotations.slots["target"])
    for region, low, high in (("rim", 0.9, 1.0), ("whole", 0.2, 0.8)):
        rows = np.flatnonzero(fresh_regions == region)
        photos = np.tile(halfway, (len(rows), 1)).astype(np.float32)
        alpha = reader.read(photos, fresh.texts[rows])["object"][:, column]
        assert low <= alpha.mean() <= high, (region, alpha.mean())


def test_a_region_seen_only_in_global_scans_gets_its_local_range_by_its_size(
    profile: SensorProfile, world: IntentWorld
) -> None:
    # Every local key of region "face" (large) is left out of training; "whole" (large) and
    # "port" (small) are seen locally. Scanned locally, "face" takes the range of a large region,
    # which the memories learn from the coverage x size binding.
    regions = np.array(world.annotations.slots["target"])
    coverage = np.array(world.annotations.slots["coverage"])
    held = (regions == "face") & (coverage == "local")
    train, test = np.flatnonzero(~held), np.flatnonzero(held)
    local_large = world.targets[np.flatnonzero((regions == "whole") & (coverage == "local"))[0], 1]

    model = ScanHDRecommender(profile, Hyperparameters(dim=2048, epochs=10, relit_views=0)).fit(
        world.images[train],
        world.texts[train],
        world.targets[train],
        world.annotations.select(train),
    )
    read = model.encoder_.reader_.read(world.images[test], world.texts[test])
    assert read["size"][:, model.encoder_.reader_.vocabularies_["size"].index("large")].min() > 0.9
    predicted = model.predict(world.images[test], world.texts[test])[:, 1]
    assert (world.targets[test, 1] == local_large).all()
    assert (predicted == local_large).mean() > 0.9


def test_annotations_without_sizes_leave_the_size_unread(
    world: IntentWorld, sides: tuple[np.ndarray, np.ndarray]
) -> None:
    train, test = sides
    given = world.annotations.select(train)
    without = Annotations(given.slots, given.objects, given.surfaces, given.phrases)
    reader = IntentReader().fit(world.images[train], world.texts[train], without)
    assert reader.vocabularies_["size"] == ()
    assert reader.read(world.images[test], world.texts[test])["size"].shape == (len(test), 0)
    encoder = IntentEncoder(dim=1100).fit(world.images[train], world.texts[train], without)
    hypervectors = encoder.transform(world.images[test], world.texts[test])
    assert np.isfinite(hypervectors).all() and np.abs(hypervectors).sum(axis=1).min() > 0


def test_linear_readers_equal_scikit_learn_probabilities_also_for_two_classes() -> None:
    rng = np.random.default_rng(1)
    inputs = rng.normal(size=(40, 5))
    for classes in (["a", "b"], ["a", "b", "c"]):
        labels = [classes[i % len(classes)] for i in range(40)]
        model = LogisticRegression().fit(inputs, labels)
        linear = _as_linear(model.coef_, model.intercept_, model.classes_, tuple(classes))
        np.testing.assert_allclose(
            linear.probabilities(inputs.astype(np.float32)), model.predict_proba(inputs), atol=1e-5
        )


def test_reader_state_round_trip_reads_the_same(
    world: IntentWorld, sides: tuple[np.ndarray, np.ndarray], reader: IntentReader
) -> None:
    test = sides[1]
    restored = IntentReader().load_state(reader.state())
    before = reader.read(world.images[test], world.texts[test])
    after = restored.read(world.images[test], world.texts[test])
    for name in FIELDS:
        np.testing.assert_array_equal(before[name], after[name])
    with pytest.raises(ValueError, match="settings"):
        IntentReader(phrase_weight=0.5).load_state(reader.state())


def test_unfitted_reader_and_encoder_refuse() -> None:
    with pytest.raises(NotFittedError):
        IntentReader().read_texts(np.zeros((1, 3), np.float32))
    with pytest.raises(NotFittedError):
        SlotEncoder(100).transform({})


def test_slot_blocks_hold_fillers_and_the_binding_of_pairs() -> None:
    encoder = SlotEncoder(dim=300, singles=("a", "b"), pairs=(("a", "b"),), seed=3).fit(
        {"a": 2, "b": 3}
    )
    posteriors = {
        "a": np.array([[1, 0], [0.5, 0.5]], np.float32),
        "b": np.array([[0, 0, 1], [0, 1, 0]], np.float32),
    }
    h = encoder.transform(posteriors)
    a, b = encoder.codebooks_["a"], encoder.codebooks_["b"]
    np.testing.assert_array_equal(h[0, :100], a[0])
    np.testing.assert_array_equal(h[0, 100:200], b[2])
    np.testing.assert_array_equal(h[0, 200:300], a[0] * b[2])
    np.testing.assert_allclose(h[1, :100], 0.5 * (a[0] + a[1]))
    again = SlotEncoder(300, ("a", "b"), (("a", "b"),), seed=3).fit({"a": 2, "b": 3})
    np.testing.assert_array_equal(again.transform(posteriors), h)


def test_slots_recommender_learns_interactions_the_projection_misses(
    profile: SensorProfile, world: IntentWorld, sides: tuple[np.ndarray, np.ndarray]
) -> None:
    train, test = sides
    slots = ScanHDRecommender(profile, Hyperparameters(dim=2048, epochs=10, relit_views=0)).fit(
        world.images[train],
        world.texts[train],
        world.targets[train],
        world.annotations.select(train),
    )
    right = (slots.predict(world.images[test], world.texts[test]) == world.targets[test]).mean(0)
    assert right.min() > 0.95, right
    projection = ScanHDRecommender(
        profile, Hyperparameters(dim=2048, epochs=10, encoding="projection")
    ).fit(world.images[train], world.texts[train], world.targets[train])
    projected = projection.predict(world.images[test], world.texts[test]) == world.targets[test]
    assert projected.mean() < right.mean()


def test_slots_recommender_needs_annotations(profile: SensorProfile, world: IntentWorld) -> None:
    with pytest.raises(ValueError, match="annotations"):
        ScanHDRecommender(profile, Hyperparameters(dim=512)).fit(
            world.images, world.texts, world.targets
        )


def test_training_readings_are_out_of_fold(world: IntentWorld) -> None:
    # In sample, every instruction's own coverage would be read with near certainty; out of
    # fold the readers have not seen it, so the training readings are less confident.
    encoder = IntentEncoder(dim=900)
    training = encoder.fit_transform(world.images, world.texts, world.annotations)
    in_sample = encoder.transform(world.images, world.texts)
    assert training.shape == in_sample.shape
    assert not np.allclose(training, in_sample)
    assert np.linalg.norm(training, axis=1).mean() < np.linalg.norm(in_sample, axis=1).mean()


def test_modality_ablation_reads_nothing_of_the_other_modality(
    world: IntentWorld, sides: tuple[np.ndarray, np.ndarray]
) -> None:
    train, test = sides
    ann = world.annotations.select(train)
    image_only = IntentReader(modalities="image").fit(world.images[train], world.texts[train], ann)
    shuffled = world.texts[test][::-1]
    np.testing.assert_array_equal(
        image_only.read_texts(world.texts[test]), image_only.read_texts(shuffled)
    )
    coverage = image_only.read(world.images[test], world.texts[test])["coverage"]
    assert coverage.shape[1] == len(COVERAGES)
    assert len(REGIONS) == len(image_only.vocabularies_["target"])
