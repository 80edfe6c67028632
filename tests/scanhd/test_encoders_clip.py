"""The CLIP encoder, run for real on a tiny randomly initialised open_clip model.

The model (one transformer layer per tower, width 32, 32x32 photos, 16-token context) is built
from a model-config JSON written here, and its weights are saved to a local file, exactly the
way a plant would bring its own architecture and checkpoint.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from scanhd.encoders import ClipEncoder, Encoder, build_encoder
from scanhd.errors import EncoderUnavailableError
from tests.tiny_clip import EMBED_DIM, save_tiny_clip_weights, tiny_clip_config


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("clip")
    config = folder / "scanhd-test-tiny-vit.json"
    config.write_text(json.dumps(tiny_clip_config()))
    wide = folder / "scanhd-test-tiny-vit-wide.json"
    wide.write_text(json.dumps(tiny_clip_config(width=48)))
    return {
        "config": config,
        "wide_config": wide,
        "weights": save_tiny_clip_weights(config, folder / "tiny.safetensors", seed=0),
        "other_weights": save_tiny_clip_weights(config, folder / "tiny-other.pt", seed=1),
        "wide_weights": save_tiny_clip_weights(wide, folder / "wide.pt", seed=0),
    }


@pytest.fixture(scope="module")
def encoder(files: dict[str, Path]) -> ClipEncoder:
    encoder = ClipEncoder(str(files["config"]), files["weights"])
    encoder.load()
    return encoder


def _photos() -> list[Image.Image]:
    rng = np.random.default_rng(0)
    sizes = [(640, 480), (100, 300), (32, 32)]
    return [Image.fromarray(rng.integers(0, 256, (h, w, 3), dtype=np.uint8)) for w, h in sizes] + [
        Image.new("L", (64, 48), 128)
    ]


TEXTS = ["check the solder joints up close", "scan the whole thing", "measure the gauge block"]


def test_fulfils_the_encoder_protocol(encoder: ClipEncoder) -> None:
    assert isinstance(encoder, Encoder)
    assert encoder.name == "clip"
    assert encoder.image_dim == encoder.text_dim == EMBED_DIM
    assert encoder.architecture == "scanhd-test-tiny-vit"


def test_photo_and_text_embeddings_are_unit_float32_rows(encoder: ClipEncoder) -> None:
    images = encoder.encode_images(_photos())
    texts = encoder.encode_texts(TEXTS)
    assert images.shape == (4, EMBED_DIM)
    assert texts.shape == (3, EMBED_DIM)
    for embeddings in (images, texts):
        assert embeddings.dtype == np.float32
        np.testing.assert_allclose(np.linalg.norm(embeddings, axis=1), 1.0, atol=1e-5)
    assert not np.allclose(images[0], images[1])
    assert not np.allclose(texts[0], texts[1])


def test_embeddings_are_deterministic_and_batch_independent(
    encoder: ClipEncoder, files: dict[str, Path]
) -> None:
    photos = _photos()
    first = encoder.encode_images(photos)
    np.testing.assert_array_equal(first, encoder.encode_images(photos))
    fresh = ClipEncoder(str(files["config"]), files["weights"], batch_size=1)
    np.testing.assert_allclose(fresh.encode_images(photos), first, atol=1e-5)
    np.testing.assert_allclose(fresh.encode_texts(TEXTS), encoder.encode_texts(TEXTS), atol=1e-5)


def test_empty_inputs_give_empty_matrices(encoder: ClipEncoder) -> None:
    assert encoder.encode_images([]).shape == (0, EMBED_DIM)
    assert encoder.encode_texts([]).shape == (0, EMBED_DIM)


def test_fingerprint_names_architecture_andsave_tiny_clip_weights(
    encoder: ClipEncoder, files: dict[str, Path]
) -> None:
    fingerprint = encoder.fingerprint()
    assert fingerprint.startswith("clip:scanhd-test-tiny-vit:")
    assert fingerprint == ClipEncoder(str(files["config"]), files["weights"]).fingerprint()
    assert fingerprint.endswith(f"@{encoder.decode_size[0]}")  # the decode size is part of it
    other = ClipEncoder(str(files["config"]), files["other_weights"])
    assert other.fingerprint() != fingerprint
    assert other.fingerprint().split(":")[:3] == fingerprint.split(":")[:3]


def test_other_weights_give_other_embeddings(encoder: ClipEncoder, files: dict[str, Path]) -> None:
    other = ClipEncoder(str(files["config"]), files["other_weights"])
    assert not np.allclose(other.encode_texts(TEXTS), encoder.encode_texts(TEXTS))


def test_missing_checkpoint_is_refused_before_anything_loads(files: dict[str, Path]) -> None:
    missing = files["weights"].with_name("absent.pt")
    with pytest.raises(EncoderUnavailableError, match=r"absent\.pt"):
        ClipEncoder(str(files["config"]), missing)


def test_pretrained_tags_and_hub_names_are_refused(files: dict[str, Path]) -> None:
    with pytest.raises(EncoderUnavailableError, match="never downloaded"):
        ClipEncoder("ViT-B-32", "openai")
    with pytest.raises(EncoderUnavailableError, match="schemas are not supported"):
        ClipEncoder("hf-hub:laion/CLIP-ViT-B-32-laion2B-s34B-b79K", files["weights"])


def test_unknown_architecture_is_refused(files: dict[str, Path]) -> None:
    with pytest.raises(EncoderUnavailableError, match="not an open_clip architecture"):
        ClipEncoder("ViT-Imaginary-99", files["weights"])


def test_malformed_config_files_are_refused(tmp_path: Path, files: dict[str, Path]) -> None:
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(EncoderUnavailableError, match="not a readable JSON"):
        ClipEncoder(str(broken), files["weights"])
    partial = tmp_path / "partial.json"
    partial.write_text(json.dumps({"embed_dim": 8}))
    with pytest.raises(EncoderUnavailableError, match="vision_cfg"):
        ClipEncoder(str(partial), files["weights"])
    with pytest.raises(EncoderUnavailableError, match="no such CLIP model-config"):
        ClipEncoder(str(tmp_path / "absent.json"), files["weights"])


def test_config_named_like_a_builtin_architecture_is_refused(
    tmp_path: Path, files: dict[str, Path]
) -> None:
    shadowing = tmp_path / "ViT-B-32.json"
    shadowing.write_text(json.dumps(tiny_clip_config()))
    with pytest.raises(EncoderUnavailableError, match="already an open_clip architecture"):
        ClipEncoder(str(shadowing), files["weights"])


def test_weights_of_another_architecture_are_refused_on_load(files: dict[str, Path]) -> None:
    mismatched = ClipEncoder(str(files["config"]), files["wide_weights"])
    with pytest.raises(EncoderUnavailableError, match="cannot be loaded as CLIP"):
        mismatched.encode_texts(TEXTS)


def test_builtin_architecture_with_foreign_weights_is_refused_without_download(
    files: dict[str, Path],
) -> None:
    encoder = ClipEncoder("ViT-S-32", files["weights"])
    assert encoder.image_dim == 384
    with pytest.raises(EncoderUnavailableError, match="cannot be loaded as CLIP ViT-S-32"):
        encoder.load()


def test_factory_builds_the_clip_encoder(files: dict[str, Path], encoder: ClipEncoder) -> None:
    built = build_encoder("clip", clip_model=str(files["config"]), clip_checkpoint=files["weights"])
    assert isinstance(built, ClipEncoder)
    assert built.fingerprint() == encoder.fingerprint()


def test_loading_switches_the_hub_libraries_offline(
    monkeypatch: pytest.MonkeyPatch, files: dict[str, Path]
) -> None:
    import huggingface_hub.constants

    monkeypatch.setenv("HF_HUB_OFFLINE", "0")
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", False)
    ClipEncoder(str(files["config"]), files["weights"]).load()
    assert huggingface_hub.constants.is_offline_mode()
    assert os.environ["HF_HUB_OFFLINE"] == "1"
