"""The canonical rules K: from an intent and a region to the five scanner parameters.

The rules read four facts only (detail, coverage, target size, target surface); the photo's
ambient lighting is not among them, which is why the lighting cross-split is meaningful.
Values are the level values of the default profile ``keyence-ljx8200``.
"""

from __future__ import annotations

from collections.abc import Mapping

from flywheel.knowledge.objects import ObjectSpec
from flywheel.knowledge.taxonomy import Coverage, Detail, Size, Slots, Surface

Parameters = dict[str, int | str]
"""A configuration: API parameter name -> level value, in profile order."""

_SAMPLING_HZ: Mapping[Detail, int] = {Detail.COARSE: 100, Detail.FINE: 1000, Detail.PRECISE: 500}
_EXPOSURE_US: Mapping[Surface, int] = {
    Surface.SPECULAR: 60,
    Surface.NEUTRAL: 120,
    Surface.DARK: 240,
    Surface.MIXED: 120,
}
_FINE_NEUTRAL_EXPOSURE_US = 240
_CMOS_LEVELS: tuple[int, ...] = (1, 5, 9)
_CMOS: Mapping[Surface, int] = {
    Surface.NEUTRAL: 1,
    Surface.DARK: 5,
    Surface.SPECULAR: 5,
    Surface.MIXED: 9,
}
_LIGHT: Mapping[Surface, str] = {
    Surface.SPECULAR: "low",
    Surface.NEUTRAL: "normal",
    Surface.MIXED: "normal",
    Surface.DARK: "high",
}


def region_parameters(
    *, detail: Detail, coverage: Coverage, size: Size, surface: Surface
) -> Parameters:
    """The canonical configuration for a scan of a region with these classes."""
    local_range = "half" if size is Size.LARGE else "quarter"
    range_x = "full" if coverage is Coverage.GLOBAL else local_range
    exposure = _EXPOSURE_US[surface]
    if surface is Surface.NEUTRAL and detail is Detail.FINE:
        exposure = _FINE_NEUTRAL_EXPOSURE_US
    cmos_index = _CMOS_LEVELS.index(_CMOS[surface])
    if detail is Detail.PRECISE:
        cmos_index = min(cmos_index + 1, len(_CMOS_LEVELS) - 1)
    return {
        "sampling_frequency": _SAMPLING_HZ[detail],
        "measurement_range_x": range_x,
        "exposure_time": exposure,
        "cmos_dynamic_range": _CMOS_LEVELS[cmos_index],
        "light_intensity": _LIGHT[surface],
    }


def canonical_parameters(slots: Slots, obj: ObjectSpec) -> Parameters:
    """The canonical configuration of ``slots`` on ``obj``.

    The target's size and surface come from the object's vocabulary; a generic target is large
    and has the object's default surface. Raises ``KeyError`` for a target the object lacks.
    """
    target = obj.target(slots.target)
    return region_parameters(
        detail=slots.detail, coverage=slots.coverage, size=target.size, surface=target.surface
    )
