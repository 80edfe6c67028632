"""Relit training photos: seeded generic light changes, and a photo reader that learns from them.

The photos are drawn here at the descriptor's 160x120: four parts told apart by colour and
pattern on a grey table, photographed under the room's light, or under a light no training photo
had (a dim, warm lamp off to one side), made by this module and not by the relighting's own
changes.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import numpy as np
import pytest
from PIL import Image

from scanhd.encoders.photometric import PhotometricDescriptor
from scanhd.encoders.relighting import relit_variant
from scanhd.intent.annotations import Annotations
from scanhd.intent.readers import OBJECT, IntentReader

HEIGHT, WIDTH = 120, 160
PARTS = {
    "board": (0.15, 0.45, 0.2),
    "anodised": (0.2, 0.25, 0.55),
    "brass": (0.6, 0.45, 0.15),
    "steel": (0.5, 0.5, 0.5),
}
PATTERNED = ("board", "brass")
TRAINING_SCENES, TEST_SCENES = range(6), range(6, 10)
RELIT_VIEWS = 2


def photo(part: str, scene: int, unseen_light: bool = False) -> Image.Image:
    """The same ``scene`` has the same table, pose and part under either light."""
    rng = np.random.default_rng([scene, list(PARTS).index(part)])
    albedo = np.array([0.35, 0.33, 0.3]) * (1 + 0.05 * rng.standard_normal((HEIGHT, WIDTH, 1)))
    h, w = int(rng.integers(40, 60)), int(rng.integers(50, 80))
    y0, x0 = int(rng.integers(15, HEIGHT - h - 15)), int(rng.integers(15, WIDTH - w - 15))
    colour = np.array(PARTS[part]) * (1 + rng.normal(0, 0.05, 3))
    pixels = colour * (1 + 0.1 * rng.standard_normal((h, w, 1)))
    if part in PATTERNED:
        rows, cols = np.mgrid[0:h, 0:w]
        pixels = pixels * (1 + 0.5 * ((rows // 6 + cols // 6) % 2))[..., None]
    albedo[y0 : y0 + h, x0 : x0 + w] = pixels
    x = np.linspace(0, 1, WIDTH)[None, :]
    if unseen_light:
        lamp = 0.25 * np.exp(x - 0.5) * np.ones((HEIGHT, 1))
        tint = np.array([1.12, 1.0, 0.85])
    else:
        lamp, tint = np.ones((HEIGHT, WIDTH)), np.ones(3)
    radiance = albedo * lamp[..., None] * tint
    radiance += np.random.default_rng([scene, 7]).normal(0, 0.004, radiance.shape)
    encoded = np.clip(radiance, 0, 1) ** (1 / 2.2)
    return Image.fromarray(np.rint(encoded * 255).astype(np.uint8))


def digest(image: Image.Image) -> bytes:
    return hashlib.sha256(image.tobytes()).digest()


@pytest.fixture(scope="module")
def scene() -> Image.Image:
    return photo("board", 0)


def test_a_relit_variant_is_the_same_for_the_same_photo_and_index(scene: Image.Image) -> None:
    first = np.asarray(relit_variant(scene, digest(scene), 0, 1.0))
    again = np.asarray(relit_variant(scene, digest(scene), 0, 1.0))
    other_index = np.asarray(relit_variant(scene, digest(scene), 1, 1.0))
    other_photo = np.asarray(relit_variant(scene, b"\1" * 32, 0, 1.0))
    np.testing.assert_array_equal(first, again)
    assert first.shape == np.asarray(scene).shape and first.dtype == np.uint8
    assert not np.array_equal(first, np.asarray(scene))
    assert not np.array_equal(first, other_index)
    assert not np.array_equal(first, other_photo)


def test_strength_zero_leaves_the_photo_as_it_was(scene: Image.Image) -> None:
    relit = np.asarray(relit_variant(scene, digest(scene), 0, 0.0)).astype(np.int64)
    assert np.abs(relit - np.asarray(scene)).max() <= 1


def _annotations(parts: Sequence[str | None], relit: np.ndarray | None) -> Annotations:
    n = len(parts)
    slots = {"coverage": ["global"] * n, "detail": ["coarse"] * n, "target": ["whole"] * n}
    return Annotations(slots, parts, ["matte"] * n, relit_images=relit)


@pytest.fixture(scope="module")
def training() -> tuple[np.ndarray, np.ndarray, Annotations]:
    describe = PhotometricDescriptor().describe_batch
    rows = [(part, scene) for part in PARTS for scene in TRAINING_SCENES]
    photos = [photo(part, scene) for part, scene in rows]
    relit = np.stack(
        [
            describe([relit_variant(p, digest(p), k, 1.0) for k in range(RELIT_VIEWS)])
            for p in photos
        ]
    )
    texts = np.random.default_rng(0).normal(size=(len(rows), 8)).astype(np.float32)
    return describe(photos), texts, _annotations([part for part, _ in rows], relit)


def test_the_photo_reader_learning_from_relit_photos_reads_parts_under_an_unseen_light(
    training: tuple[np.ndarray, np.ndarray, Annotations],
) -> None:
    images, texts, annotations = training
    describe = PhotometricDescriptor().describe_batch
    rows = [(part, scene) for part in PARTS for scene in TEST_SCENES]
    seen = describe([photo(part, scene) for part, scene in rows])
    unseen = describe([photo(part, scene, unseen_light=True) for part, scene in rows])
    truth = [part for part, _ in rows]
    read: dict[int, tuple[float, float]] = {}
    for views in (0, RELIT_VIEWS):
        reader = IntentReader(relit_views=views).fit(images, texts, annotations)
        columns = [reader.vocabularies_[OBJECT].index(part) for part in truth]
        under_seen, under_unseen = reader.read_images(seen), reader.read_images(unseen)
        assert (under_seen.argmax(axis=1) == columns).mean() >= 0.9
        shift = 0.5 * np.abs(under_seen - under_unseen).sum(axis=1).mean()
        right = (under_unseen.argmax(axis=1) == columns).mean()
        read[views] = (float(shift), float(right))
    # The room light alone moves the posterior of the reader of photos only, and misleads it.
    assert read[0][0] > 0.3 and read[0][1] < 0.75
    assert read[RELIT_VIEWS][0] < read[0][0] / 2
    assert read[RELIT_VIEWS][1] >= 0.9


def test_a_reader_asked_for_more_relit_views_than_given_is_refused(
    training: tuple[np.ndarray, np.ndarray, Annotations],
) -> None:
    images, texts, annotations = training
    with pytest.raises(ValueError, match=r"learns from 3 relit variants .* carry 2"):
        IntentReader(relit_views=3).fit(images, texts, annotations)
    plain = _annotations(list(annotations.objects), None)
    with pytest.raises(ValueError, match=r"learns from 2 relit variants .* carry 0"):
        IntentReader(relit_views=2).fit(images, texts, plain)
    # Relit photos given to a reader that was not asked for them change nothing.
    without = IntentReader().fit(images, texts, plain).read_images(images)
    ignored = IntentReader().fit(images, texts, annotations).read_images(images)
    np.testing.assert_array_equal(without, ignored)


def test_annotations_select_their_relit_photos_and_check_their_shape(
    training: tuple[np.ndarray, np.ndarray, Annotations],
) -> None:
    _, _, annotations = training
    assert annotations.relit_images is not None
    chosen = annotations.select([3, 0])
    assert chosen.relit_images is not None
    np.testing.assert_array_equal(chosen.relit_images, annotations.relit_images[[3, 0]])
    with pytest.raises(ValueError, match=r"relit images must have shape \(24, k, d\)"):
        _annotations(list(annotations.objects), annotations.relit_images[:5])
