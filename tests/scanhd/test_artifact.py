import json
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from scanhd import artifact
from scanhd.errors import ArtifactError, EncoderMismatchError
from scanhd.hyperparameters import Hyperparameters
from scanhd.profile import SensorProfile, parse_profile
from scanhd.recommender import ScanHDRecommender

from .conftest import Embeddings
from .intent_world import IntentWorld


@pytest.fixture(scope="module")
def saved(
    tmp_path_factory: pytest.TempPathFactory, profile: SensorProfile, train_set: Embeddings
) -> tuple[Path, ScanHDRecommender]:
    model = ScanHDRecommender(
        profile, Hyperparameters(encoding="projection", dim=1024, binding="both", seed=11, epochs=3)
    ).fit(train_set.images, train_set.texts, train_set.targets)
    path = tmp_path_factory.mktemp("models") / "model.scanhd"
    artifact.save(path, model, manifest_of(model, len(train_set.targets)))
    return path, model


def manifest_of(model: ScanHDRecommender, samples: int) -> dict[str, object]:
    return artifact.build_manifest(
        model,
        encoder_name="lite",
        encoder_fingerprint="enc-a",
        image_dim=40,
        text_dim=64,
        data_hash="d" * 64,
        samples=samples,
        metrics={"validation": {"x": 1}},
    )


def test_round_trip_predicts_identically(
    saved: tuple[Path, ScanHDRecommender], test_set: Embeddings
) -> None:
    path, model = saved
    loaded = artifact.load(path, encoder_fingerprint="enc-a")
    assert loaded.recommender.hyperparameters == model.hyperparameters
    assert np.array_equal(
        loaded.recommender.predict(test_set.images, test_set.texts),
        model.predict(test_set.images, test_set.texts),
    )
    manifest = loaded.manifest
    assert manifest["profile"]["name"] == "keyence-ljx8200"
    assert manifest["dimensions"] == {"image": 40, "text": 64, "hypervector": 1024}
    assert manifest["hyperparameters"]["seed"] == 11
    assert manifest["hyperparameters"]["binding"] == "both"
    assert manifest["training"]["data_hash"] == "d" * 64
    assert loaded.version == manifest["version"]


def test_artifact_is_a_plain_zip_of_json_and_npy(saved: tuple[Path, ScanHDRecommender]) -> None:
    with zipfile.ZipFile(saved[0]) as archive:
        names = set(archive.namelist())
    assert "manifest.json" in names
    assert "memory.exposure_time.npy" in names
    assert all(name == "manifest.json" or name.endswith(".npy") for name in names)
    # Loadable without pickle as an npz.
    with np.load(saved[0], allow_pickle=False) as arrays:
        assert arrays["memory.exposure_time"].shape == (3, 1024)


def test_another_encoder_is_refused(saved: tuple[Path, ScanHDRecommender]) -> None:
    with pytest.raises(EncoderMismatchError, match="trained with encoder lite"):
        artifact.load(saved[0], encoder_fingerprint="enc-b")


def test_corrupt_and_truncated_files_are_refused(
    saved: tuple[Path, ScanHDRecommender], tmp_path: Path
) -> None:
    data = saved[0].read_bytes()
    with pytest.raises(ArtifactError, match="not a readable model artifact"):
        artifact.load(data[: len(data) // 2])
    flipped = bytearray(data)
    # Flip a byte inside the stored (uncompressed) prototype data, far from any header.
    offset = data.index(b"memory.light_intensity.npy") + 400
    flipped[offset] ^= 0xFF
    with pytest.raises(ArtifactError):
        artifact.load(bytes(flipped))
    with pytest.raises(ArtifactError, match="cannot be read"):
        artifact.load(tmp_path / "absent.scanhd")


def test_other_profile_levels_are_refused(saved: tuple[Path, ScanHDRecommender]) -> None:
    other = parse_profile(
        '{"name": "keyence-ljx8200", "parameters": ['
        '{"name": "sampling_frequency", "levels": [100, 200, 1000]},'
        '{"name": "measurement_range_x", "levels": ["full", "half", "quarter"]},'
        '{"name": "exposure_time", "levels": [60, 120, 240]},'
        '{"name": "cmos_dynamic_range", "levels": [1, 5, 9]},'
        '{"name": "light_intensity", "levels": ["low", "normal", "high"]}]}',
        "other.json",
    )
    with pytest.raises(ArtifactError, match="other levels"):
        artifact.load(saved[0], profile=other)


def test_save_is_atomic(
    saved: tuple[Path, ScanHDRecommender], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path, model = saved
    manifest = artifact.load(path).manifest
    target = tmp_path / "out.scanhd"

    def fail(*args: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr("os.fsync", fail)
    with pytest.raises(OSError, match="disk full"):
        artifact.save(target, model, manifest)
    assert list(tmp_path.iterdir()) == []


def rewrite(
    source: Path,
    target: Path,
    hyperparameters: dict[str, object],
    dropped_arrays: str | tuple[str, ...] = (),
) -> None:
    """Copy an artifact as an older version saved it.

    Each named hyperparameter is set, or removed where given as None, and every array whose
    name starts with ``dropped_arrays`` is left out.
    """
    with zipfile.ZipFile(source) as archive, zipfile.ZipFile(target, "w") as copy:
        manifest = json.loads(archive.read("manifest.json"))
        for name, value in hyperparameters.items():
            manifest["hyperparameters"].pop(name, None)
            if value is not None:
                manifest["hyperparameters"][name] = value
        kept = [name for name in manifest["arrays"] if not name.startswith(dropped_arrays)]
        manifest["arrays"] = {name: manifest["arrays"][name] for name in kept}
        copy.writestr("manifest.json", json.dumps(manifest))
        for name in kept:
            copy.writestr(f"{name}.npy", archive.read(f"{name}.npy"))


def test_a_model_saved_with_a_learning_rate_loads_and_answers_the_same(
    saved: tuple[Path, ScanHDRecommender], tmp_path: Path, test_set: Embeddings
) -> None:
    path, model = saved
    assert "learning_rate" not in artifact.load(path).manifest["hyperparameters"]
    rewrite(path, tmp_path / "older.scanhd", {"learning_rate": 0.05})
    loaded = artifact.load(tmp_path / "older.scanhd").recommender
    assert loaded.hyperparameters == model.hyperparameters
    assert np.array_equal(
        loaded.predict(test_set.images, test_set.texts),
        model.predict(test_set.images, test_set.texts),
    )


def test_a_hyperparameter_unknown_or_out_of_range_is_refused(
    saved: tuple[Path, ScanHDRecommender], tmp_path: Path
) -> None:
    path, _ = saved
    rewrite(path, tmp_path / "newer.scanhd", {"warmup": 3})
    with pytest.raises(
        ArtifactError, match=r"hyperparameters this build does not know: \['warmup'\]"
    ):
        artifact.load(tmp_path / "newer.scanhd")
    rewrite(path, tmp_path / "broken.scanhd", {"batch_size": 0})
    with pytest.raises(ArtifactError, match="batch_size must be at least 1, not 0"):
        artifact.load(tmp_path / "broken.scanhd")


def test_a_model_saved_before_joint_decoding_loads_with_independent_decoding(
    saved: tuple[Path, ScanHDRecommender], tmp_path: Path, test_set: Embeddings
) -> None:
    path, model = saved
    rewrite(path, tmp_path / "older.scanhd", {"unknown_penalty": None}, "configurations.")
    loaded = artifact.load(tmp_path / "older.scanhd").recommender
    assert loaded.hyperparameters.unknown_penalty == 0
    scores = model.scores(test_set.images, test_set.texts)
    expected = np.stack([block.argmax(axis=1) for block in scores], axis=1)
    assert np.array_equal(loaded.predict(test_set.images, test_set.texts), expected)
    # Joint decoding without the configurations it decodes over is refused, not guessed.
    rewrite(path, tmp_path / "broken.scanhd", {"unknown_penalty": 0.05}, "configurations.")
    with pytest.raises(ArtifactError, match="no configurations"):
        artifact.load(tmp_path / "broken.scanhd")


def test_a_model_saved_before_the_readouts_reads_the_whole_hypervector(
    tmp_path: Path,
    profile: SensorProfile,
    train_set: Embeddings,
    test_set: Embeddings,
) -> None:
    whole = ScanHDRecommender(
        profile, Hyperparameters(encoding="projection", dim=1024, epochs=3, readouts="whole")
    ).fit(train_set.images, train_set.texts, train_set.targets)
    artifact.save(tmp_path / "whole.scanhd", whole, manifest_of(whole, len(train_set.targets)))
    rewrite(tmp_path / "whole.scanhd", tmp_path / "older.scanhd", {"readouts": None}, "readouts")
    loaded = artifact.load(tmp_path / "older.scanhd").recommender
    assert loaded.hyperparameters.readouts == "whole"
    np.testing.assert_array_equal(
        loaded.predict(test_set.images, test_set.texts),
        whole.predict(test_set.images, test_set.texts),
    )
    # Read by driver, the same class hypervectors would be compared on other segments.
    rewrite(
        tmp_path / "whole.scanhd",
        tmp_path / "misread.scanhd",
        {"readouts": "by_driver"},
        "readouts",
    )
    with pytest.raises(ArtifactError, match="reads its memories as"):
        artifact.load(tmp_path / "misread.scanhd")


def test_a_model_saved_before_the_slots_encoding_loads_as_the_projection_it_was(
    saved: tuple[Path, ScanHDRecommender], tmp_path: Path, test_set: Embeddings
) -> None:
    path, model = saved
    rewrite(path, tmp_path / "older.scanhd", {"encoding": None}, "no array is dropped")
    loaded = artifact.load(tmp_path / "older.scanhd").recommender
    assert loaded.hyperparameters.encoding == "projection"
    np.testing.assert_array_equal(
        loaded.predict(test_set.images, test_set.texts),
        model.predict(test_set.images, test_set.texts),
    )
    # Read as the slots encoding, its projection arrays mean nothing: refused, not misread.
    rewrite(path, tmp_path / "misread.scanhd", {"encoding": "slots"}, "no array is dropped")
    with pytest.raises(ArtifactError, match="arrays do not fit"):
        artifact.load(tmp_path / "misread.scanhd")


@pytest.fixture(scope="module")
def saved_slots(
    tmp_path_factory: pytest.TempPathFactory, profile: SensorProfile, intent_world: IntentWorld
) -> tuple[Path, ScanHDRecommender]:
    world = intent_world
    model = ScanHDRecommender(profile, Hyperparameters(dim=1024, epochs=3, relit_views=0)).fit(
        world.images, world.texts, world.targets, world.annotations
    )
    path = tmp_path_factory.mktemp("slots") / "slots.scanhd"
    artifact.save(path, model, manifest_of(model, len(world.targets)))
    return path, model


def test_a_slots_model_round_trips_with_its_readers(
    saved_slots: tuple[Path, ScanHDRecommender], intent_world: IntentWorld
) -> None:
    world = intent_world
    path, model = saved_slots
    loaded = artifact.load(path).recommender
    assert loaded.hyperparameters.encoding == "slots"
    for before, after in zip(
        model.scores(world.images, world.texts),
        loaded.scores(world.images, world.texts),
        strict=True,
    ):
        np.testing.assert_array_equal(before, after)


def test_a_slots_model_saved_before_the_size_reader_is_refused_with_retrain(
    saved_slots: tuple[Path, ScanHDRecommender], tmp_path: Path
) -> None:
    rewrite(saved_slots[0], tmp_path / "older.scanhd", {}, "encoder.reader.compat")
    with pytest.raises(ArtifactError, match=r"earlier version of the slots encoding.*retrain"):
        artifact.load(tmp_path / "older.scanhd")


def test_a_model_whose_reader_learned_from_relit_photos_round_trips_and_says_so(
    tmp_path: Path, profile: SensorProfile, intent_world: IntentWorld
) -> None:
    world = intent_world
    # Stand-in relit embeddings: each photo's, moved as a light would move it.
    shift = np.random.default_rng(5).normal(size=(len(world.images), 2, world.images.shape[1]))
    relit = (world.images[:, None, :] + 0.5 * shift).astype(np.float32)
    annotations = replace(world.annotations, relit_images=relit)
    hyperparameters = Hyperparameters(dim=1024, epochs=3, relit_views=2, relighting_strength=0.5)
    model = ScanHDRecommender(profile, hyperparameters).fit(
        world.images, world.texts, world.targets, annotations
    )
    plain = ScanHDRecommender(profile, Hyperparameters(dim=1024, epochs=3, relit_views=0)).fit(
        world.images, world.texts, world.targets, world.annotations
    )
    photo_reader = "encoder.reader.photo.weights"
    assert not np.array_equal(model.state()[photo_reader], plain.state()[photo_reader])
    path = tmp_path / "relit.scanhd"
    artifact.save(path, model, manifest_of(model, len(world.targets)))
    loaded = artifact.load(path)
    assert loaded.manifest["hyperparameters"]["relit_views"] == 2
    assert loaded.manifest["hyperparameters"]["relighting_strength"] == 0.5
    assert loaded.recommender.hyperparameters == hyperparameters
    for before, after in zip(
        model.scores(world.images, world.texts),
        loaded.recommender.scores(world.images, world.texts),
        strict=True,
    ):
        np.testing.assert_array_equal(before, after)


def test_a_slots_model_saved_before_relit_photos_loads_as_trained(
    saved_slots: tuple[Path, ScanHDRecommender], tmp_path: Path, intent_world: IntentWorld
) -> None:
    path, model = saved_slots
    rewrite(path, tmp_path / "older.scanhd", {"relit_views": None, "relighting_strength": None})
    loaded = artifact.load(tmp_path / "older.scanhd").recommender
    assert loaded.hyperparameters == model.hyperparameters
    assert loaded.hyperparameters.relit_views == 0
    for before, after in zip(
        model.scores(intent_world.images, intent_world.texts),
        loaded.scores(intent_world.images, intent_world.texts),
        strict=True,
    ):
        np.testing.assert_array_equal(before, after)
