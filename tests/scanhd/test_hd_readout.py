import numpy as np
import pytest

from scanhd.hd.memory import AssociativeMemory
from scanhd.hd.readout import READOUTS, ReadoutMemory

DIM = 1200
SEGMENTS = {"instruction": (0, 300), "photo": (300, 600), "binding": (600, DIM)}


def bipolar_samples(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Three classes, each a noisy copy of its own random bipolar centre."""
    rng = np.random.default_rng(seed)
    centres = np.where(np.random.default_rng(99).random((3, DIM)) < 0.5, -1.0, 1.0)
    labels = rng.integers(0, 3, n)
    flips = rng.random((n, DIM)) < 0.3
    hypervectors = np.where(flips, -centres[labels], centres[labels]).astype(np.float32)
    return hypervectors, labels.astype(np.int64)


def flipped(hypervectors: np.ndarray, segment: str) -> np.ndarray:
    start, end = SEGMENTS[segment]
    changed = hypervectors.copy()
    changed[:, start:end] *= -1
    return changed


@pytest.fixture(scope="module")
def samples() -> tuple[np.ndarray, np.ndarray]:
    return bipolar_samples(300, seed=0)


@pytest.mark.parametrize(
    ("readout", "ignored", "read"),
    [
        ("instruction", "photo", "binding"),
        ("observation", "binding", "photo"),
        ("whole", None, "photo"),
    ],
)
def test_a_readout_scores_only_the_segments_it_reads(
    readout: str, ignored: str | None, read: str, samples: tuple[np.ndarray, np.ndarray]
) -> None:
    hypervectors, labels = samples
    memory = ReadoutMemory(AssociativeMemory(3, epochs=3), SEGMENTS, readout).fit(
        hypervectors, labels
    )  # type: ignore[arg-type]
    scores = memory.scores(hypervectors[:20])
    if ignored is not None:
        np.testing.assert_allclose(memory.scores(flipped(hypervectors[:20], ignored)), scores)
    assert not np.allclose(memory.scores(flipped(hypervectors[:20], read)), scores)
    assert (memory.predict(hypervectors) == labels).mean() > 0.95


@pytest.mark.parametrize("readout", READOUTS)
def test_the_query_matrix_gives_the_scores_in_one_product(
    readout: str, samples: tuple[np.ndarray, np.ndarray]
) -> None:
    hypervectors, labels = samples
    memory = ReadoutMemory(AssociativeMemory(3, epochs=2), SEGMENTS, readout).fit(
        hypervectors, labels
    )  # type: ignore[arg-type]
    np.testing.assert_allclose(
        hypervectors @ memory.query_matrix().T, memory.scores(hypervectors), atol=1e-5
    )


def test_observation_scores_are_the_weighted_mean_of_both_modalities(
    samples: tuple[np.ndarray, np.ndarray],
) -> None:
    hypervectors, labels = samples
    memory = ReadoutMemory(AssociativeMemory(3, epochs=0), SEGMENTS, "observation").fit(
        hypervectors, labels
    )
    text = AssociativeMemory(3, epochs=0).fit(hypervectors[:, 0:300], labels)
    photo = AssociativeMemory(3, epochs=0).fit(hypervectors[:, 300:600], labels)
    expected = (
        text.scores(hypervectors[:, 0:300]) / 3 + 2 * photo.scores(hypervectors[:, 300:600]) / 3
    )
    np.testing.assert_allclose(memory.scores(hypervectors), expected, atol=1e-6)


def test_the_whole_readout_is_the_plain_memory(samples: tuple[np.ndarray, np.ndarray]) -> None:
    hypervectors, labels = samples
    memory = ReadoutMemory(AssociativeMemory(3, epochs=4, seed=5), SEGMENTS, "whole").fit(
        hypervectors, labels
    )
    plain = AssociativeMemory(3, epochs=4, seed=5).fit(hypervectors, labels)
    np.testing.assert_array_equal(memory.prototypes_, plain.prototypes_)


def test_prototypes_round_trip_and_unlearning(samples: tuple[np.ndarray, np.ndarray]) -> None:
    hypervectors, labels = samples
    memory = ReadoutMemory(AssociativeMemory(3, epochs=0), SEGMENTS, "observation").fit(
        hypervectors[:200], labels[:200]
    )
    before = memory.prototypes_
    assert not before[:, 600:].any()  # the observation readout leaves the binding unread
    weights = memory.partial_fit(hypervectors[200:], labels[200:])
    assert weights.shape == (100, 2)
    memory.unlearn(hypervectors[200:], labels[200:], weights)
    np.testing.assert_allclose(memory.prototypes_, before, atol=1e-4)
    restored = ReadoutMemory(AssociativeMemory(3), SEGMENTS, "observation").load_prototypes(before)
    np.testing.assert_allclose(
        restored.scores(hypervectors), memory.scores(hypervectors), atol=1e-5
    )


def test_bad_readouts_and_empty_segments_are_refused(
    samples: tuple[np.ndarray, np.ndarray],
) -> None:
    hypervectors, labels = samples
    with pytest.raises(ValueError, match="readout must be one of"):
        ReadoutMemory(AssociativeMemory(3), SEGMENTS, "photo").fit(hypervectors, labels)  # type: ignore[arg-type]
    no_unimodal = {"instruction": (0, 0), "photo": (0, 0), "binding": (0, DIM)}
    with pytest.raises(ValueError, match="has no dimensions"):
        ReadoutMemory(AssociativeMemory(3), no_unimodal, "observation").fit(hypervectors, labels)
    # The whole readout needs no unimodal segment.
    whole = ReadoutMemory(AssociativeMemory(3, epochs=1), no_unimodal, "whole").fit(
        hypervectors, labels
    )
    assert whole.prototypes_.shape == (3, DIM)
