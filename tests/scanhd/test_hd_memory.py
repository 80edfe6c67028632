import numpy as np
import pytest

from scanhd.errors import NotFittedError
from scanhd.hd.memory import STEP, AssociativeMemory
from scanhd.hd.ops import random_bipolar


def _noisy_classes(n: int, seed: int, flip: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    centres = random_bipolar(3, 2048, np.random.default_rng(99)).astype(np.float32)
    labels = rng.integers(0, 3, n)
    flips = np.where(rng.random((n, 2048)) < flip, -1.0, 1.0).astype(np.float32)
    return centres[labels] * flips, labels.astype(np.int64), centres


def test_single_pass_learns_class_prototypes() -> None:
    hypervectors, labels, centres = _noisy_classes(300, 0, flip=0.4)
    memory = AssociativeMemory(3, epochs=0).fit(hypervectors, labels)
    assert memory.prototypes_.shape == (3, 2048)
    assert np.array_equal(memory.classes_, [0, 1, 2])
    # Each prototype points at its own class centre.
    alignment = (memory.prototypes_ @ centres.T).argmax(axis=1)
    assert alignment.tolist() == [0, 1, 2]
    test, test_labels, _ = _noisy_classes(200, 1, flip=0.4)
    assert (memory.predict(test) == test_labels).mean() > 0.95


def test_adaptive_update_adds_less_for_well_represented_samples() -> None:
    hypervectors, labels, _ = _noisy_classes(50, 2, flip=0.1)
    memory = AssociativeMemory(3, batch_size=1, epochs=0)
    weights = memory.partial_fit(hypervectors, labels)
    # The first sample of each class meets an empty prototype and gets the full step;
    # later ones resemble their prototype and get less.
    first = {int(label): weights[i] for i, label in reversed(list(enumerate(labels)))}
    for label, weight in first.items():
        assert weight == pytest.approx(STEP)
        later = weights[labels == label][1:]
        assert (later < weight).all()


def test_refinement_fixes_training_errors() -> None:
    rng = np.random.default_rng(3)
    hypervectors = np.where(rng.random((600, 512)) < 0.5, -1.0, 1.0).astype(np.float32)
    labels = rng.integers(0, 3, 600).astype(np.int64)  # arbitrary labels: memorisation only
    single = AssociativeMemory(3, epochs=0).fit(hypervectors, labels)
    refined = AssociativeMemory(3, epochs=30, margin=0.0).fit(hypervectors, labels)
    single_acc = (single.predict(hypervectors) == labels).mean()
    refined_acc = (refined.predict(hypervectors) == labels).mean()
    assert single_acc < 0.85
    assert refined_acc > 0.99


def test_partial_fit_keeps_state_and_fit_resets() -> None:
    hypervectors, labels, _ = _noisy_classes(100, 4, flip=0.3)
    memory = AssociativeMemory(3, epochs=0).fit(hypervectors[:50], labels[:50])
    before = memory.prototypes_.copy()
    memory.partial_fit(hypervectors[50:], labels[50:])
    assert not np.array_equal(before, memory.prototypes_)
    memory.fit(hypervectors[:50], labels[:50])
    np.testing.assert_allclose(memory.prototypes_, before)


def test_unlearn_subtracts_the_recorded_contribution() -> None:
    hypervectors, labels, _ = _noisy_classes(80, 5, flip=0.3)
    memory = AssociativeMemory(3, epochs=0).fit(hypervectors[:60], labels[:60])
    before = memory.prototypes_.copy()
    weights = memory.partial_fit(hypervectors[60:], labels[60:])
    memory.unlearn(hypervectors[60:], labels[60:], weights)
    np.testing.assert_allclose(memory.prototypes_, before, atol=1e-4)


def test_refuses_unfitted_and_bad_labels() -> None:
    memory = AssociativeMemory(3)
    with pytest.raises(NotFittedError, match="not trained"):
        memory.predict(np.ones((1, 8), dtype=np.float32))
    with pytest.raises(ValueError, match=r"labels must lie in 0\.\.2"):
        memory.fit(np.ones((2, 8), dtype=np.float32), np.array([0, 3]))
    with pytest.raises(ValueError, match="expected 2 labels"):
        memory.fit(np.ones((2, 8), dtype=np.float32), np.array([0]))


def test_margin_refinement_widens_the_lead_of_the_true_class() -> None:
    rng = np.random.default_rng(6)
    hypervectors = np.where(rng.random((300, 1024)) < 0.5, -1.0, 1.0).astype(np.float32)
    labels = rng.integers(0, 3, 300).astype(np.int64)

    def smallest_lead(memory: AssociativeMemory) -> float:
        scores = memory.scores(hypervectors)
        own = scores[np.arange(len(labels)), labels]
        scores[np.arange(len(labels)), labels] = -np.inf
        return float(np.min(own - scores.max(axis=1)))

    plain = AssociativeMemory(3, epochs=30, margin=0.0).fit(hypervectors, labels)
    wide = AssociativeMemory(3, epochs=30, margin=0.02).fit(hypervectors, labels)
    assert smallest_lead(plain) >= 0.0  # separable: the paper's rule stops at zero errors
    assert smallest_lead(wide) > smallest_lead(plain) + 0.01


def test_refinement_pushes_away_every_rival_within_the_margin() -> None:
    # A sample of class 0 that classes 1 and 2 both crowd: one step must lower both rivals.
    rng = np.random.default_rng(7)
    sample = np.where(rng.random((1, 256)) < 0.5, -1.0, 1.0).astype(np.float32)
    variants = sample * np.where(rng.random((3, 256)) < 0.2, -1.0, 1.0).astype(np.float32)
    memory = AssociativeMemory(3, epochs=0, margin=0.5, batch_size=1)
    memory.fit(variants, np.array([0, 1, 2]))
    before = memory.scores(sample)[0]
    memory.refine(sample, np.array([0]), epochs=1)
    after = memory.scores(sample)[0]
    assert after[0] > before[0]
    assert after[1] < before[1] and after[2] < before[2]
