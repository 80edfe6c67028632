import numpy as np
import pytest

from scanhd.errors import NotFittedError
from scanhd.hd.configurations import ConfigurationSet


def blocks(*rows: list[list[float]]) -> list[np.ndarray]:
    """Per parameter, an ``(n, k)`` block of scores from one list of rows each."""
    return [np.asarray(block, dtype=np.float32) for block in rows]


def test_counts_grow_with_learning_and_shrink_with_unlearning() -> None:
    known = ConfigurationSet(2).fit(np.array([[0, 1], [0, 1], [2, 0]]))
    assert known.configurations_.tolist() == [[0, 1], [2, 0]]
    assert known.counts_.tolist() == [2, 1]
    known.partial_fit(np.array([[1, 1], [2, 0]]))
    assert known.configurations_.tolist() == [[0, 1], [1, 1], [2, 0]]
    assert known.counts_.tolist() == [2, 1, 2]
    known.unlearn(np.array([[1, 1], [0, 1]]))
    assert known.configurations_.tolist() == [[0, 1], [2, 0]]
    assert known.counts_.tolist() == [1, 2]
    with pytest.raises(ValueError, match="never learned"):
        known.unlearn(np.array([[1, 1]]))
    # A refused unlearning leaves the counts as they were.
    assert known.counts_.tolist() == [1, 2]


# Parameter 0 alone prefers level 0 slightly, parameter 1 level 2 strongly; (0, 2) is unknown.
SCORES = blocks([[0.5, 0.45, 0.0]], [[0.1, 0.0, 0.9]])


def test_a_known_configuration_beats_an_unknown_one_by_more_than_the_penalty() -> None:
    known = ConfigurationSet(2, unknown_penalty=0.1).fit(np.array([[0, 0], [1, 2]]))
    chosen, margins = known.decode(SCORES)
    # (1, 2) sums to 1.35; the unknown (0, 2) to 1.4 less 0.1.
    assert chosen.tolist() == [[1, 2]]
    # Parameter 0's best rival is the unknown (0, 2) at 1.3; parameter 1's the known (0, 0),
    # at 0.6.
    np.testing.assert_allclose(margins, [[0.05, 0.75]], atol=1e-6)


def test_strong_enough_evidence_reaches_an_unknown_configuration() -> None:
    known = ConfigurationSet(2, unknown_penalty=0.01).fit(np.array([[0, 0], [1, 2]]))
    chosen, margins = known.decode(SCORES)
    assert chosen.tolist() == [[0, 2]]
    # 1.39 against the known (1, 2) at 1.35 and (0, 0) at 0.6.
    np.testing.assert_allclose(margins, [[0.04, 0.79]], atol=1e-6)


def test_no_penalty_is_each_parameters_own_argmax_and_lead() -> None:
    known = ConfigurationSet(2, unknown_penalty=0.0).fit(np.array([[0, 0], [1, 2]]))
    chosen, margins = known.decode(SCORES)
    assert chosen.tolist() == [[0, 2]]
    np.testing.assert_allclose(margins, [[0.05, 0.8]], atol=1e-6)


def test_an_infinite_penalty_answers_known_configurations_only() -> None:
    known = ConfigurationSet(2, unknown_penalty=float("inf")).fit(np.array([[0, 0], [1, 2]]))
    chosen, margins = known.decode(SCORES)
    assert chosen.tolist() == [[1, 2]]
    np.testing.assert_allclose(margins, [[0.75, 0.75]], atol=1e-6)


@pytest.mark.parametrize("penalty", [0.03, float("inf")])
def test_nothing_learned_decodes_each_parameter_on_its_own(penalty: float) -> None:
    empty = ConfigurationSet(2, penalty).fit(np.zeros((0, 2), dtype=np.int64))
    chosen, margins = empty.decode(SCORES)
    assert chosen.tolist() == [[0, 2]]
    np.testing.assert_allclose(margins, [[0.05, 0.8]], atol=1e-6)


def test_bad_input_is_refused_with_the_shape_it_expected() -> None:
    with pytest.raises(NotFittedError):
        ConfigurationSet(2).decode(SCORES)
    known = ConfigurationSet(2)
    with pytest.raises(ValueError, match=r"shape \(n, 2\)"):
        known.fit(np.array([[0, 1, 2]]))
    with pytest.raises(ValueError, match="0 or more"):
        known.fit(np.array([[0, -1]]))
    with pytest.raises(ValueError, match="2 score blocks"):
        known.fit(np.array([[0, 1]])).decode(SCORES[:1])


def test_state_round_trips_and_refuses_counts_that_do_not_fit() -> None:
    known = ConfigurationSet(3).fit(np.array([[0, 1, 2], [2, 1, 0], [0, 1, 2]]))
    restored = ConfigurationSet(3).load_state(known.state())
    assert restored.configurations_.tolist() == known.configurations_.tolist()
    assert restored.counts_.tolist() == [2, 1]
    with pytest.raises(ValueError, match="positive"):
        ConfigurationSet(3).load_state({**known.state(), "counts": np.array([2, 0])})
    with pytest.raises(ValueError, match="one per configuration"):
        ConfigurationSet(3).load_state({**known.state(), "counts": np.array([2])})
