from dataclasses import dataclass

import numpy as np
import pytest

from .intent_world import IntentWorld, make_intent_world


@dataclass(frozen=True)
class Embeddings:
    """Clustered stand-in embeddings whose labels need both modalities.

    Each sample draws an image cluster and a text cluster. As the default profile's
    ``driven_by`` says of its parameters, 0 and 1 follow the text cluster, 2 and 4 the image
    cluster, and 3 an interaction of both.
    """

    images: np.ndarray
    texts: np.ndarray
    targets: np.ndarray


def make_embeddings(n: int, seed: int, noise: float = 0.3) -> Embeddings:
    rng = np.random.default_rng(seed)
    structure = np.random.default_rng(1234)
    image_centres = structure.normal(size=(6, 40)).astype(np.float32) + 3.0
    text_centres = structure.normal(size=(6, 64)).astype(np.float32) + 1.0
    image_cluster = rng.integers(0, 6, n)
    text_cluster = rng.integers(0, 6, n)
    images = image_centres[image_cluster] + noise * rng.normal(size=(n, 40)).astype(np.float32)
    texts = text_centres[text_cluster] + noise * rng.normal(size=(n, 64)).astype(np.float32)
    targets = np.stack(
        [
            text_cluster % 3,
            (text_cluster // 2) % 3,
            (image_cluster // 2) % 3,
            (image_cluster * (text_cluster % 2)) % 3,
            image_cluster % 3,
        ],
        axis=1,
    ).astype(np.int64)
    return Embeddings(images.astype(np.float32), texts.astype(np.float32), targets)


@pytest.fixture(scope="session")
def train_set() -> Embeddings:
    return make_embeddings(1500, seed=1)


@pytest.fixture(scope="session")
def test_set() -> Embeddings:
    return make_embeddings(500, seed=2)


@pytest.fixture(scope="session")
def intent_world() -> IntentWorld:
    return make_intent_world()
