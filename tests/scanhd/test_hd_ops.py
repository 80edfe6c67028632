import numpy as np

from scanhd.hd.ops import bind, bundle, cosine_similarity, random_bipolar, sign


def test_random_bipolar_is_seeded_balanced_and_bipolar() -> None:
    first = random_bipolar(200, 300, np.random.default_rng(7))
    again = random_bipolar(200, 300, np.random.default_rng(7))
    other = random_bipolar(200, 300, np.random.default_rng(8))
    assert set(np.unique(first)) == {-1, 1}
    assert np.array_equal(first, again)
    assert not np.array_equal(first, other)
    assert abs(first.mean()) < 0.02


def test_sign_is_bipolar_even_at_zero() -> None:
    assert sign(np.array([-2.0, 0.0, 3.0], dtype=np.float32)).tolist() == [-1.0, 1.0, 1.0]


def test_binding_is_quasi_orthogonal_and_bundling_stays_similar() -> None:
    rng = np.random.default_rng(0)
    a, b, c, d = (random_bipolar(1, 10_000, rng).astype(np.float32) for _ in range(4))
    bound = bind(a, b)
    assert abs(cosine_similarity(bound, a)[0, 0]) < 0.05
    assert np.array_equal(bind(bound, b), a)  # bipolar binding is its own inverse
    bundled = bundle(a, b, c)
    assert cosine_similarity(bundled, a)[0, 0] > 0.4
    assert abs(cosine_similarity(bundled, d)[0, 0]) < 0.05


def test_cosine_similarity_shapes_and_zero_prototypes() -> None:
    queries = np.array([[1, 0], [0, 2]], dtype=np.float32)
    prototypes = np.array([[1, 1], [0, 0], [0, -3]], dtype=np.float32)
    result = cosine_similarity(queries, prototypes)
    assert result.shape == (2, 3)
    np.testing.assert_allclose(result, [[2**-0.5, 0, 0], [2**-0.5, 0, -1]], atol=1e-6)
