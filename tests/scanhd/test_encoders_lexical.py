import numpy as np

from scanhd.encoders.lexical import lexical_features


def test_rows_are_unit_and_the_same_in_every_call() -> None:
    texts = ["Check the solder joints up close", "Entire part, quick outline", "!!!"]
    first, again = lexical_features(texts, 512), lexical_features(list(texts), 512)
    np.testing.assert_array_equal(first, again)
    np.testing.assert_allclose(np.linalg.norm(first[:2], axis=1), 1.0, rtol=1e-6)
    assert not first[2].any()  # no word, no vector


def test_shared_words_make_instructions_similar_and_case_does_not_matter() -> None:
    a, b, c, d = lexical_features(
        [
            "measure just the jaw precisely",
            "measure just the handle precisely",
            "entire board at a glance",
            "MEASURE JUST THE JAW PRECISELY",
        ]
    )
    assert a @ b > 0.5 > a @ c
    np.testing.assert_array_equal(a, d)


def test_one_word_is_readable_by_a_linear_reader() -> None:
    # "entire" against no "entire" is one fixed direction, whatever the other words.
    rng = np.random.default_rng(0)
    fillers = ["scan", "the", "top", "side", "board", "quickly", "please", "now"]
    texts, marked = [], []
    for _ in range(200):
        words = list(rng.choice(fillers, size=5))
        has = bool(rng.random() < 0.5)
        if has:
            words.insert(int(rng.integers(0, 5)), "entire")
        texts.append(" ".join(words))
        marked.append(has)
    features = lexical_features(texts)
    direction = lexical_features(["entire"])[0]
    scores = features @ direction
    assert min(scores[np.array(marked)]) > max(scores[~np.array(marked)])
