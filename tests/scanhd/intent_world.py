"""A small world with the default world's structure, in stand-in embeddings.

Each key is an object, a coverage, a detail and a target region, seen in several views. The
instruction embedding is the sum of a vector per coverage, detail and region word plus noise;
the photo embedding the object's centre plus noise. Regions have a size and a surface; the
generic region takes its object's surface. The five labels follow the shape of the canonical
rules: sampling from the detail, range from the coverage and the region's size, the other three
from the surface (and the detail).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanhd.intent.annotations import Annotations

OBJECTS = ("alpha", "beta", "gamma", "delta")
OBJECT_SURFACE = {"alpha": "shiny", "beta": "matte", "gamma": "dark", "delta": "matte"}
REGIONS = {  # region -> (size, surface or None for the object's own)
    "whole": ("large", None),
    "rim": ("small", "shiny"),
    "face": ("large", "dark"),
    "port": ("small", "matte"),
}
COVERAGES, DETAILS = ("global", "local"), ("coarse", "fine", "precise")
SURFACES = ("shiny", "matte", "dark")
TEXT_DIM, IMAGE_DIM = 96, 24


@dataclass(frozen=True)
class IntentWorld:
    images: np.ndarray
    texts: np.ndarray
    targets: np.ndarray
    annotations: Annotations
    keys: list[str]


def make_intent_world(views: int = 6, seed: int = 0, noise: float = 0.25) -> IntentWorld:
    structure = np.random.default_rng(99)
    words = {
        word: structure.normal(size=TEXT_DIM).astype(np.float32)
        for word in (*COVERAGES, *DETAILS, *REGIONS)
    }
    centres = {obj: 2 * structure.normal(size=IMAGE_DIM).astype(np.float32) for obj in OBJECTS}
    rng = np.random.default_rng(seed)
    images, texts, targets, keys = [], [], [], []
    slots, objects, surfaces, sizes = [], [], [], []
    for obj in OBJECTS:
        for coverage in COVERAGES:
            for detail in DETAILS:
                for region, (size, own_surface) in REGIONS.items():
                    surface = own_surface or OBJECT_SURFACE[obj]
                    text = words[coverage] + words[detail] + words[region]
                    text = text + noise * rng.normal(size=TEXT_DIM).astype(np.float32)
                    label = _labels(coverage, detail, size, surface)
                    for _ in range(views):
                        photo = centres[obj] + noise * rng.normal(size=IMAGE_DIM)
                        images.append(photo.astype(np.float32))
                        texts.append(text)
                        targets.append(label)
                        keys.append(f"{obj}-{coverage}-{detail}-{region}")
                        slots.append({"coverage": coverage, "detail": detail, "target": region})
                        objects.append(obj)
                        surfaces.append(surface)
                        sizes.append(size)
    annotations = Annotations(
        {name: [row[name] for row in slots] for name in ("coverage", "detail", "target")},
        objects,
        surfaces,
        {region: words[region] for region in REGIONS},
        sizes=sizes,
    )
    return IntentWorld(
        np.stack(images), np.stack(texts), np.asarray(targets, np.int64), annotations, keys
    )


def _labels(coverage: str, detail: str, size: str, surface: str) -> list[int]:
    sampling = DETAILS.index(detail)
    extent = 0 if coverage == "global" else (1 if size == "large" else 2)
    exposure = {"shiny": 0, "matte": 1, "dark": 2}[surface]
    if surface == "matte" and detail == "fine":
        exposure = 2
    dynamic = min(2, {"shiny": 1, "matte": 0, "dark": 1}[surface] + (detail == "precise"))
    light = {"shiny": 0, "matte": 1, "dark": 2}[surface]
    return [sampling, extent, exposure, dynamic, light]
