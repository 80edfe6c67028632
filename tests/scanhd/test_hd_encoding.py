import numpy as np
import pytest

from scanhd.errors import NotFittedError
from scanhd.hd.encoding import BINDINGS, BindingEncoder
from scanhd.hd.ops import cosine_similarity

from .conftest import Embeddings


@pytest.mark.parametrize("binding", BINDINGS)
def test_encoding_is_bipolar_seeded_and_similarity_preserving(
    binding: str, train_set: Embeddings
) -> None:
    images, texts = train_set.images[:200], train_set.texts[:200]
    encoder = BindingEncoder(dim=4096, binding=binding, seed=3).fit(images, texts)  # type: ignore[arg-type]
    hypervectors = encoder.transform(images, texts)
    assert hypervectors.shape == (200, 4096)
    assert set(np.unique(hypervectors)) == {-1.0, 1.0}
    again = BindingEncoder(dim=4096, binding=binding, seed=3).fit(images, texts)  # type: ignore[arg-type]
    assert np.array_equal(again.transform(images, texts), hypervectors)
    # A slightly perturbed pair stays much closer than an unrelated pair.
    nudged = encoder.transform(images[:1] + 0.01, texts[:1] + 0.01)
    near = cosine_similarity(nudged, hypervectors[:1])[0, 0]
    far = cosine_similarity(hypervectors[:1], hypervectors[1:]).min()
    assert near > 0.9 > far


def test_centring_removes_the_shared_offset(train_set: Embeddings) -> None:
    # The stand-in embeddings sit far from the origin; without centring they would all
    # encode to nearly the same hypervector.
    encoder = BindingEncoder(dim=4096, seed=0).fit(train_set.images, train_set.texts)
    hypervectors = encoder.transform(train_set.images[:100], train_set.texts[:100])
    mean_similarity = cosine_similarity(hypervectors, hypervectors).mean()
    assert mean_similarity < 0.3


def test_single_modality_ignores_the_other(train_set: Embeddings) -> None:
    images, texts = train_set.images[:50], train_set.texts[:50]
    image_only = BindingEncoder(dim=2048, modalities="image").fit(images, texts)
    shuffled_texts = texts[::-1]
    assert np.array_equal(
        image_only.transform(images, texts), image_only.transform(images, shuffled_texts)
    )


def test_state_round_trip_and_unfitted_refusal(train_set: Embeddings) -> None:
    with pytest.raises(NotFittedError):
        BindingEncoder().transform(train_set.images[:1], train_set.texts[:1])
    encoder = BindingEncoder(dim=1024, binding="both", seed=5).fit(
        train_set.images, train_set.texts
    )
    restored = BindingEncoder(dim=1024, binding="both", seed=5).load_state(encoder.state())
    assert np.array_equal(
        restored.transform(train_set.images[:20], train_set.texts[:20]),
        encoder.transform(train_set.images[:20], train_set.texts[:20]),
    )


def test_unimodal_dimensions_carry_one_modality_each(train_set: Embeddings) -> None:
    images, texts = train_set.images[:50], train_set.texts[:50]
    encoder = BindingEncoder(dim=1000, binding="both", unimodal_share=0.5).fit(images, texts)
    assert encoder.layout_.tolist() == [250, 500, 750]
    hypervectors = encoder.transform(images, texts)
    other_texts = encoder.transform(images, texts[::-1])
    other_images = encoder.transform(images[::-1], texts)
    # The first quarter follows the instruction alone, the second the photo alone; the bound
    # half changes with either.
    assert np.array_equal(other_images[:, :250], hypervectors[:, :250])
    assert not np.array_equal(other_texts[:, :250], hypervectors[:, :250])
    assert np.array_equal(other_texts[:, 250:500], hypervectors[:, 250:500])
    assert not np.array_equal(other_images[:, 250:500], hypervectors[:, 250:500])
    for changed in (other_texts, other_images):
        assert not np.array_equal(changed[:, 500:750], hypervectors[:, 500:750])
        assert not np.array_equal(changed[:, 750:], hypervectors[:, 750:])


def test_a_model_without_or_with_another_layout_is_refused(train_set: Embeddings) -> None:
    encoder = BindingEncoder(dim=1024, unimodal_share=0.5).fit(train_set.images, train_set.texts)
    state = encoder.state()
    with pytest.raises(KeyError):
        BindingEncoder(dim=1024).load_state({k: v for k, v in state.items() if k != "layout"})
    with pytest.raises(ValueError, match="layout"):
        BindingEncoder(dim=1024, unimodal_share=0.0).load_state(state)
