"""The 16 objects of the default world, their target regions and the target vocabulary.

Every target of the knowledge-base table is kept as written there; a few further regions per
object make the language richer. A target name keeps one size class on every object that has
it, so the words of an instruction decide the X range, while the surface class of a shared name
may differ between objects (a chrome wrench's handle is specular, a screwdriver's is neutral):
that ambiguity is what the photo resolves.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum

from flywheel.knowledge.taxonomy import Size, Surface


class Category(StrEnum):
    """The object families of the default world."""

    PHONE = "phone"
    PCB = "pcb"
    GPU = "gpu"
    IC_MODULE = "ic_module"
    TOOL = "tool"
    CALIBRATION = "calibration"


@dataclass(frozen=True)
class Target:
    """A region an instruction can ask for, with the classes the canonical rules read."""

    name: str
    size: Size
    surface: Surface


GENERIC_TARGET_NAMES: tuple[str, ...] = ("whole object", "top surface", "outer contour")
"""Targets every object takes; they are large and have the object's default surface."""


@dataclass(frozen=True)
class ObjectSpec:
    """One object of the world: what it is, what it is made of and what can be inspected."""

    id: str
    category: Category
    default_surface: Surface
    targets: tuple[Target, ...]
    """The object-specific regions, without the generic ones."""
    spoken_names: tuple[str, ...]
    """How an operator calls the object; none of them occurs inside a target name."""

    def target(self, name: str) -> Target:
        """The region called ``name`` (case-insensitive), generic targets included.

        Raises ``KeyError`` when the object has no such region.
        """
        wanted = name.strip().casefold()
        for target in self.targets:
            if target.name.casefold() == wanted:
                return target
        for generic in GENERIC_TARGET_NAMES:
            if generic == wanted:
                return Target(generic, Size.LARGE, self.default_surface)
        raise KeyError(f"{self.id} has no target named {name!r}")

    @property
    def vocabulary(self) -> tuple[str, ...]:
        """Every target name this object takes: its own regions, then the generic ones."""
        return tuple(target.name for target in self.targets) + GENERIC_TARGET_NAMES


def _targets(*rows: tuple[str, Size, Surface]) -> tuple[Target, ...]:
    return tuple(Target(name, size, surface) for name, size, surface in rows)


L, S = Size.LARGE, Size.SMALL
SPEC, NEU, DARK, MIX = Surface.SPECULAR, Surface.NEUTRAL, Surface.DARK, Surface.MIXED

OBJECTS: tuple[ObjectSpec, ...] = (
    ObjectSpec(
        "phone_glossy",
        Category.PHONE,
        SPEC,
        _targets(
            ("screen", L, SPEC),
            ("camera module", S, SPEC),
            ("charging port", S, DARK),
            ("side buttons", S, SPEC),
            ("speaker grille", S, DARK),
        ),
        ("glossy phone", "shiny smartphone", "glass-backed phone"),
    ),
    ObjectSpec(
        "phone_matte",
        Category.PHONE,
        NEU,
        _targets(
            ("back cover", L, NEU),
            ("camera bump", S, SPEC),
            ("logo", S, NEU),
            ("side buttons", S, NEU),
        ),
        ("matte phone", "matte smartphone", "phone with the matte back"),
    ),
    ObjectSpec(
        "pcb_green",
        Category.PCB,
        MIX,
        _targets(
            ("solder joints", S, MIX),
            ("silkscreen markings", S, NEU),
            ("header pins", S, SPEC),
            ("component area", L, MIX),
            ("mounting holes", S, NEU),
            ("USB connector", S, SPEC),
        ),
        ("green PCB", "green circuit board", "green controller board"),
    ),
    ObjectSpec(
        "pcb_blue",
        Category.PCB,
        MIX,
        _targets(
            ("edge connector", S, SPEC),
            ("capacitor bank", L, MIX),
            ("mounting holes", S, NEU),
            ("solder joints", S, MIX),
            ("voltage regulator", S, DARK),
        ),
        ("blue PCB", "blue circuit board", "blue power board"),
    ),
    ObjectSpec(
        "pcb_black_dense",
        Category.PCB,
        DARK,
        _targets(
            ("BGA footprint", S, MIX),
            ("board edge", L, DARK),
            ("test pads", S, SPEC),
            ("via field", S, MIX),
        ),
        ("black PCB", "dense black circuit board", "black high-density PCB"),
    ),
    ObjectSpec(
        "gpu_heatsink",
        Category.GPU,
        SPEC,
        _targets(
            ("heatsink fins", L, SPEC),
            ("fan hub", S, DARK),
            ("PCIe connector", S, SPEC),
            ("heat pipes", S, SPEC),
            ("mounting screws", S, SPEC),
        ),
        ("GPU cooler", "graphics card cooler", "GPU cooling assembly"),
    ),
    ObjectSpec(
        "gpu_board",
        Category.GPU,
        MIX,
        _targets(
            ("VRM area", L, MIX),
            ("memory chips", S, DARK),
            ("GPU die", S, SPEC),
            ("PCIe connector", S, SPEC),
            ("power connector", S, DARK),
        ),
        ("GPU board", "bare graphics card", "graphics card PCB"),
    ),
    ObjectSpec(
        "ic_qfp",
        Category.IC_MODULE,
        MIX,
        _targets(
            ("leads", S, SPEC),
            ("package marking", S, DARK),
            ("package body", L, DARK),
            ("pin 1 mark", S, DARK),
        ),
        ("QFP chip", "QFP package", "quad flat package"),
    ),
    ObjectSpec(
        "ic_bga",
        Category.IC_MODULE,
        DARK,
        _targets(
            ("solder balls", S, SPEC),
            ("substrate", L, NEU),
            ("mold cap", L, DARK),
            ("package marking", S, DARK),
        ),
        ("BGA chip", "BGA package", "ball grid array package"),
    ),
    ObjectSpec(
        "wrench_chrome",
        Category.TOOL,
        SPEC,
        _targets(
            ("jaw", S, SPEC),
            ("handle", L, SPEC),
            ("box end", S, SPEC),
            ("size stamp", S, SPEC),
        ),
        ("chrome wrench", "wrench", "chrome spanner"),
    ),
    ObjectSpec(
        "pliers_black",
        Category.TOOL,
        DARK,
        _targets(
            ("cutting edge", S, DARK),
            ("pivot joint", S, DARK),
            ("handle grips", L, DARK),
            ("jaw", S, DARK),
        ),
        ("black pliers", "pliers", "black side cutters"),
    ),
    ObjectSpec(
        "caliper_aluminium",
        Category.TOOL,
        NEU,
        _targets(
            ("scale markings", S, NEU),
            ("measuring jaws", S, SPEC),
            ("beam", L, NEU),
            ("depth rod", S, SPEC),
        ),
        ("aluminium caliper", "caliper", "vernier caliper"),
    ),
    ObjectSpec(
        "screwdriver_steel",
        Category.TOOL,
        MIX,
        _targets(
            ("tip", S, SPEC),
            ("handle", L, NEU),
            ("shaft", L, SPEC),
        ),
        ("screwdriver", "steel screwdriver", "flathead screwdriver"),
    ),
    ObjectSpec(
        "gauge_block_ceramic",
        Category.CALIBRATION,
        NEU,
        _targets(
            ("top face", L, NEU),
            ("edges", S, NEU),
            ("side faces", L, NEU),
            ("size engraving", S, NEU),
        ),
        ("ceramic gauge block", "gauge block", "ceramic reference block"),
    ),
    ObjectSpec(
        "step_block_steel",
        Category.CALIBRATION,
        SPEC,
        _targets(
            ("step edges", S, SPEC),
            ("step faces", L, SPEC),
            ("base face", L, SPEC),
        ),
        ("steel step block", "step block", "steel step gauge"),
    ),
    ObjectSpec(
        "block_anodized_black",
        Category.CALIBRATION,
        DARK,
        _targets(
            ("cavity", S, DARK),
            ("slot", S, DARK),
            ("top face", L, DARK),
            ("edges", S, DARK),
            ("threaded holes", S, DARK),
        ),
        ("black anodized block", "anodized block", "black test block"),
    ),
)

OBJECTS_BY_ID: Mapping[str, ObjectSpec] = {obj.id: obj for obj in OBJECTS}


def get_object(object_id: str) -> ObjectSpec:
    """The object called ``object_id``; raises ``KeyError`` naming the known ids otherwise."""
    try:
        return OBJECTS_BY_ID[object_id]
    except KeyError:
        raise KeyError(f"unknown object {object_id!r}; known: {sorted(OBJECTS_BY_ID)}") from None


def is_generic_target(name: str) -> bool:
    """Whether ``name`` is one of the targets every object takes."""
    return name.strip().casefold() in GENERIC_TARGET_NAMES


def objects_with_target(name: str) -> tuple[ObjectSpec, ...]:
    """The objects whose vocabulary has ``name`` (case-insensitive), in world order.

    A generic target name returns every object; an unknown name returns nothing.
    """
    found = []
    for obj in OBJECTS:
        try:
            obj.target(name)
        except KeyError:
            continue
        found.append(obj)
    return tuple(found)


def specific_target_names() -> tuple[str, ...]:
    """Every object-specific target name of the world, each once, in first-seen order."""
    names: dict[str, None] = {}
    for obj in OBJECTS:
        for target in obj.targets:
            names.setdefault(target.name, None)
    return tuple(names)
