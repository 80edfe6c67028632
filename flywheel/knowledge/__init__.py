"""The knowledge base of the default world as typed data: taxonomy, objects, canonical rules."""

from flywheel.knowledge.objects import (
    GENERIC_TARGET_NAMES,
    OBJECTS,
    OBJECTS_BY_ID,
    Category,
    ObjectSpec,
    Target,
    get_object,
    is_generic_target,
    objects_with_target,
    specific_target_names,
)
from flywheel.knowledge.rules import Parameters, canonical_parameters, region_parameters
from flywheel.knowledge.taxonomy import Coverage, Detail, Size, Slots, Surface, Task

__all__ = [
    "GENERIC_TARGET_NAMES",
    "OBJECTS",
    "OBJECTS_BY_ID",
    "Category",
    "Coverage",
    "Detail",
    "ObjectSpec",
    "Parameters",
    "Size",
    "Slots",
    "Surface",
    "Target",
    "Task",
    "canonical_parameters",
    "get_object",
    "is_generic_target",
    "objects_with_target",
    "region_parameters",
    "specific_target_names",
]
