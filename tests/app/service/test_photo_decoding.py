"""Photos are answered as what they show, whatever their bit depth.

The small model's answer moves in steps with the photo, so a test picks a photo of the world
whose answer the misreading it guards against would change.
"""

import io
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image

from tests.app.service.conftest import Service


def png(image: Image.Image) -> bytes:
    buffer = io.BytesIO()
    image.save(buffer, format="PNG")
    return buffer.getvalue()


def scores(service: Service, data: bytes) -> list[float]:
    response = service.recommend(data)
    assert response.status_code == 200, response.text
    parameters = response.json()["parameters"]
    return [score for choice in parameters.values() for score in choice["scores"].values()]


def telling_photo(
    service: Service, photos: list[Image.Image], misread: Callable[[Image.Image], Image.Image]
) -> Image.Image:
    """The first of ``photos`` whose answer changes when it is read as ``misread`` reads it."""
    state = service.state
    recommender = state.registry.current.recommender
    texts = state.encoder.encode_texts(["check the solder joints up close"])
    for image in photos:
        read, wrong = (
            recommender.scores(state.encoder.encode_images([candidate]), texts)
            for candidate in (image, misread(image))
        )
        if not all(np.allclose(a, b, atol=1e-3) for a, b in zip(read, wrong, strict=True)):
            return image
    raise AssertionError("no photo of the world tells the misreading apart")


def test_a_16_bit_grey_photo_is_answered_as_its_8_bit_twin(
    service: Service, world_photos: list[Path]
) -> None:
    greys = [Image.open(path).convert("L").convert("RGB") for path in world_photos]
    image = telling_photo(
        service, greys, lambda image: Image.new("RGB", image.size, (255, 255, 255))
    )  # a 16-bit photo clipped to 8 bits is all white
    grey = np.asarray(image.convert("L"))
    assert grey.max() >= 128  # so the 16-bit copy uses its top bit, as a 16-bit camera does
    sixteen_bit = Image.fromarray(grey.astype(np.uint16) * 257)
    assert sixteen_bit.mode == "I;16"
    expected = scores(service, png(Image.fromarray(grey)))
    assert np.allclose(scores(service, png(sixteen_bit)), expected, atol=1e-5)
