"""The service's batched inference against the recommender's own, on the real lite encoder."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from PIL import Image

from scanhd.arrays import FloatArray
from scanhd.encoders import LiteEncoder
from scanhd.hyperparameters import Hyperparameters
from scanhd.profile import SensorProfile
from scanhd.recommender import ScanHDRecommender
from scanhd.serving import Inference

from .test_encoders_cache import CountingEncoder

INSTRUCTIONS = [
    f"scan the {part} {detail}"
    for part in ("bracket", "phone shell", "heat sink", "gear")
    for detail in ("quickly", "at fine detail", "for its edges")
]


@dataclass(frozen=True)
class Pairs:
    images: FloatArray
    texts: FloatArray
    instructions: list[str]


@pytest.fixture(scope="module")
def lite() -> LiteEncoder:
    return LiteEncoder()


def photos(n: int, seed: int) -> list[Image.Image]:
    """Noisy plain photos of one random colour each."""
    rng = np.random.default_rng(seed)
    colours = rng.integers(0, 256, (n, 1, 1, 3))
    pixels = np.clip(colours + rng.normal(0, 25, (n, 120, 160, 3)), 0, 255).astype(np.uint8)
    return [Image.fromarray(frame) for frame in pixels]


def pairs(encoder: LiteEncoder, n: int, seed: int) -> Pairs:
    """``n`` photos with instructions that repeat, each instruction embedded on its own."""
    rng = np.random.default_rng(seed)
    instructions = [INSTRUCTIONS[i] for i in rng.integers(0, len(INSTRUCTIONS), n)]
    texts = np.concatenate([encoder.encode_texts([text]) for text in instructions])
    return Pairs(encoder.encode_images(photos(n, seed)), texts, instructions)


@pytest.fixture(scope="module")
def queries(lite: LiteEncoder) -> Pairs:
    return pairs(lite, 40, seed=2)


def trained(profile: SensorProfile, lite: LiteEncoder, seed: int) -> ScanHDRecommender:
    train = pairs(lite, 120, seed=1)
    targets = np.random.default_rng(seed).integers(0, 3, (120, len(profile.parameters)))
    model = ScanHDRecommender(
        profile, Hyperparameters(encoding="projection", dim=2048, epochs=3, seed=seed)
    ).fit(train.images, train.texts, targets)
    # Thresholds above most margins, so that the uncertainty (unrounded) is part of each answer.
    held_out = pairs(lite, 60, seed=3)
    model.calibrate(held_out.images, held_out.texts, targets[:60])
    return model


@pytest.fixture(scope="module")
def model(profile: SensorProfile, lite: LiteEncoder) -> ScanHDRecommender:
    return trained(profile, lite, seed=0)


@pytest.fixture(scope="module")
def other_model(profile: SensorProfile, lite: LiteEncoder) -> ScanHDRecommender:
    return trained(profile, lite, seed=7)


def test_a_batch_is_answered_as_the_recommender_answers_it(
    lite: LiteEncoder, model: ScanHDRecommender, queries: Pairs
) -> None:
    answers = Inference(lite, text_cache_size=64).recommend(
        model, queries.images, queries.instructions
    )

    assert answers == model.recommend(queries.images, queries.texts)
    assert any(answer.uncertainty > 0 for answer in answers)
    levels = [
        [spec.levels.index(answer.parameters[spec.name].value) for spec in model.profile.parameters]
        for answer in answers
    ]
    assert np.array_equal(levels, model.predict(queries.images, queries.texts))


def test_one_pair_at_a_time_is_answered_exactly_as_the_recommender_answers_it(
    lite: LiteEncoder, model: ScanHDRecommender, queries: Pairs
) -> None:
    inference = Inference(lite, text_cache_size=64)
    for row, instruction in enumerate(queries.instructions):
        alone = slice(row, row + 1)
        assert inference.recommend(model, queries.images[alone], [instruction]) == (
            model.recommend(queries.images[alone], queries.texts[alone])
        )


def test_the_caches_answer_what_an_uncached_call_computes(
    lite: LiteEncoder, model: ScanHDRecommender, queries: Pairs
) -> None:
    counting = CountingEncoder(lite)
    cached = Inference(counting, text_cache_size=64)
    uncached = Inference(lite, text_cache_size=0, projection_cache_size=0)
    expected = uncached.recommend(model, queries.images, queries.instructions)

    cached.embed_instructions(queries.instructions)
    assert counting.texts_seen == len(set(queries.instructions)) < len(queries.instructions)
    for _ in range(2):
        assert cached.recommend(model, queries.images, queries.instructions) == expected
    assert counting.texts_seen == len(set(queries.instructions))
    assert np.array_equal(cached.embed_instructions(queries.instructions), queries.texts)


def test_a_swapped_model_never_reads_the_projections_of_the_one_before(
    lite: LiteEncoder, model: ScanHDRecommender, other_model: ScanHDRecommender, queries: Pairs
) -> None:
    inference = Inference(lite, text_cache_size=64)
    for serving in (model, other_model, model):
        answers = inference.recommend(serving, queries.images, queries.instructions)
        assert answers == serving.recommend(queries.images, queries.texts)
    assert model.recommend(queries.images, queries.texts) != other_model.recommend(
        queries.images, queries.texts
    )


def test_an_empty_batch_has_no_answers(lite: LiteEncoder, model: ScanHDRecommender) -> None:
    inference = Inference(lite, text_cache_size=64)
    assert inference.recommend(model, np.zeros((0, lite.image_dim), np.float32), []) == []
    assert inference.embed_instructions([]).shape == (0, lite.text_dim)
