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


def test_photo_offsets_are_seeded_saved_and_leave_the_projections_alone(
    train_set: Embeddings,
) -> None:
    images, texts = train_set.images[:300], train_set.texts[:300]
    plain = BindingEncoder(dim=2048, seed=4, image_offset=0.0).fit(images, texts)
    offset = BindingEncoder(dim=2048, seed=4, image_offset=0.5).fit(images, texts)
    assert np.array_equal(plain.image_projection_, offset.image_projection_)
    assert not plain.image_offsets_.any()
    assert offset.image_offsets_.std() == pytest.approx(0.5, rel=0.1)
    shift = offset.project_images(images) - plain.project_images(images)
    np.testing.assert_allclose(
        shift, np.broadcast_to(offset.image_offsets_, shift.shape), atol=1e-5
    )
    # The offsets pin part of the photo's dimensions: its views agree on more of them.
    photo = slice(int(offset.layout_[0]), int(offset.layout_[1]))
    plain_agreement = cosine_similarity(
        plain.transform(images, texts)[:, photo], plain.transform(images, texts)[:, photo]
    ).mean()
    offset_agreement = cosine_similarity(
        offset.transform(images, texts)[:, photo], offset.transform(images, texts)[:, photo]
    ).mean()
    assert offset_agreement > plain_agreement + 0.05
    # The instruction alone never sees them.
    text_only = BindingEncoder(dim=2048, seed=4, modalities="text").fit(images, texts)
    assert not text_only.project_images(images).any()


def test_a_state_without_offsets_loads_only_for_a_model_without_them(
    train_set: Embeddings,
) -> None:
    images, texts = train_set.images[:100], train_set.texts[:100]
    arrays = BindingEncoder(dim=1024, seed=1, image_offset=0.0).fit(images, texts).state()
    older = {name: value for name, value in arrays.items() if name != "image_offsets"}
    restored = BindingEncoder(dim=1024, seed=1, image_offset=0.0).load_state(older)
    assert not restored.image_offsets_.any()
    with pytest.raises(ValueError, match="no image_offsets"):
        BindingEncoder(dim=1024, seed=1, image_offset=0.5).load_state(older)
    with pytest.raises(ValueError, match="image_offset must be 0 or more"):
        BindingEncoder(dim=1024, image_offset=-1.0).fit(images, texts)
