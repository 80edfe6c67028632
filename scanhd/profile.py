"""Sensor profiles: the parameter space of one scanner, kept as data.

A profile lists the controllable parameters with their ordered levels and units, and the
constraints a configuration must satisfy. A plant with another sensor adds a JSON file of the
same shape (see ``profiles/keyence-ljx8200.json``) instead of changing code.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from scanhd.errors import InvalidConfigurationError, ProfileError

Level = int | str
"""One discrete level of a parameter: a number (Hz, us, a gain step) or a name."""

DEFAULT_PROFILE = "keyence-ljx8200"

Driver = Literal["instruction", "observation", "both"]
DRIVERS: tuple[Driver, ...] = ("instruction", "observation", "both")


@dataclass(frozen=True)
class ParameterSpec:
    """One controllable parameter with its levels in ordinal order."""

    name: str
    label: str
    unit: str | None
    levels: tuple[Level, ...]
    win1: bool
    """Whether a prediction one level off counts as near-correct (Win@1) for this parameter."""
    driven_by: Driver = "both"
    """What mainly decides the parameter: the ``instruction``, the ``observation`` (the photo),
    or ``both`` together; the recommender reads its memory from the matching segments."""

    @property
    def keys(self) -> tuple[str, ...]:
        """The levels as strings, as used for score maps in JSON."""
        return tuple(str(level) for level in self.levels)

    def index_of(self, value: object) -> int:
        """Ordinal index of ``value``; raises if it is not exactly one of the levels.

        Numbers must be given as numbers and names as strings; nothing is rounded or snapped.
        """
        numeric = isinstance(self.levels[0], int)
        right_kind = isinstance(value, int | float) if numeric else isinstance(value, str)
        if isinstance(value, bool) or not right_kind:
            kind = "a number" if numeric else "a string"
            raise InvalidConfigurationError(
                self.name, f"expected {kind}, one of {list(self.levels)}; got {value!r}"
            )
        for index, level in enumerate(self.levels):
            if value == level:
                return index
        unit = f" {self.unit}" if self.unit else ""
        raise InvalidConfigurationError(
            self.name,
            f"{value!r}{unit} is not a level of this sensor profile; allowed: {list(self.levels)}",
        )


@dataclass(frozen=True)
class ExposureLimit:
    """Exposure must fit in the sampling period: ``exposure_us <= margin * 1e6 / frequency_hz``."""

    exposure: str
    frequency: str
    duty_margin: float


@dataclass(frozen=True)
class SensorProfile:
    """The parameter space and validity rules of one sensor."""

    name: str
    sensor: str
    parameters: tuple[ParameterSpec, ...]
    exposure_limit: ExposureLimit | None
    forbidden: tuple[Mapping[str, Level], ...]

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter API names in profile order."""
        return tuple(spec.name for spec in self.parameters)

    def spec(self, name: str) -> ParameterSpec:
        """The parameter called ``name``."""
        for spec in self.parameters:
            if spec.name == name:
                return spec
        raise KeyError(name)

    def fingerprint(self) -> dict[str, Any]:
        """A JSON-ready description that two compatible profiles share exactly."""
        return {
            "name": self.name,
            "parameters": [[spec.name, list(spec.levels)] for spec in self.parameters],
        }

    def encode(self, configuration: Mapping[str, object]) -> dict[str, int]:
        """Validate a full configuration and return each parameter's ordinal index.

        Raises :class:`InvalidConfigurationError` naming the first offending field: a missing or
        unknown parameter, a value that is not a level, an exposure that does not fit in the
        sampling period, or a forbidden combination.
        """
        unknown = sorted(set(configuration) - set(self.names))
        if unknown:
            raise InvalidConfigurationError(unknown[0], "not a parameter of this sensor profile")
        indices: dict[str, int] = {}
        for spec in self.parameters:
            if spec.name not in configuration:
                raise InvalidConfigurationError(spec.name, "missing")
            indices[spec.name] = spec.index_of(configuration[spec.name])
        values = {name: self.spec(name).levels[index] for name, index in indices.items()}
        self._check_exposure(values)
        for combination in self.forbidden:
            if all(values.get(name) == level for name, level in combination.items()):
                field = next(iter(combination))
                raise InvalidConfigurationError(
                    field, f"the combination {dict(combination)} is forbidden by the profile"
                )
        return indices

    def decode(self, indices: Mapping[str, int]) -> dict[str, Level]:
        """Turn ordinal indices back into level values."""
        return {spec.name: spec.levels[indices[spec.name]] for spec in self.parameters}

    def _check_exposure(self, values: Mapping[str, Level]) -> None:
        limit = self.exposure_limit
        if limit is None:
            return
        exposure, frequency = values[limit.exposure], values[limit.frequency]
        assert isinstance(exposure, int) and isinstance(frequency, int)
        longest = limit.duty_margin * 1e6 / frequency
        if exposure > longest:
            raise InvalidConfigurationError(
                limit.exposure,
                f"{exposure} us does not fit in the sampling period at {frequency} Hz "
                f"(at most {longest:.0f} us)",
            )


def load_profile(name_or_path: str | Path = DEFAULT_PROFILE) -> SensorProfile:
    """Load a bundled profile by name, or a profile file by path."""
    path = Path(name_or_path)
    if path.suffix == ".json" or path.exists():
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ProfileError(str(path), "(file)", f"cannot be read: {exc.strerror}") from exc
        return parse_profile(text, str(path))
    bundled = resources.files("scanhd.profiles").joinpath(f"{name_or_path}.json")
    if not bundled.is_file():
        names = sorted(
            item.name.removesuffix(".json")
            for item in resources.files("scanhd.profiles").iterdir()
            if item.name.endswith(".json")
        )
        raise ProfileError(
            str(name_or_path),
            "name",
            f"no bundled profile of that name (bundled: {', '.join(names)}) and no such file",
        )
    return parse_profile(bundled.read_text(encoding="utf-8"), f"{name_or_path}.json")


def parse_profile(text: str, source: str) -> SensorProfile:
    """Parse and validate the JSON text of a profile; ``source`` names it in errors."""
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ProfileError(
            source, "(file)", f"not valid JSON: {exc.msg} at line {exc.lineno}"
        ) from exc
    reader = _Reader(source)
    top = reader.mapping(raw, "(top level)")
    name = reader.string(top, "name")
    parameters = tuple(
        _parse_parameter(reader, item, f"parameters[{i}]")
        for i, item in enumerate(reader.sequence(top, "parameters", nonempty=True))
    )
    names = [spec.name for spec in parameters]
    for i, parameter_name in enumerate(names):
        if parameter_name in names[:i]:
            raise ProfileError(source, f"parameters[{i}].name", f"duplicate '{parameter_name}'")
    limit = None
    if top.get("exposure_limit") is not None:
        limit = _parse_limit(reader, top, parameters)
    forbidden = tuple(
        _parse_combination(reader, item, f"forbidden[{i}]", parameters)
        for i, item in enumerate(reader.sequence(top, "forbidden", required=False))
    )
    return SensorProfile(
        name=name,
        sensor=str(top.get("sensor", name)),
        parameters=parameters,
        exposure_limit=limit,
        forbidden=forbidden,
    )


def _parse_parameter(reader: _Reader, raw: object, where: str) -> ParameterSpec:
    item = reader.mapping(raw, where)
    levels = reader.sequence(item, "levels", nonempty=True, where=where)
    if len(levels) < 2:
        raise ProfileError(reader.source, f"{where}.levels", "needs at least two levels")
    numeric = all(isinstance(level, int) and not isinstance(level, bool) for level in levels)
    named = all(isinstance(level, str) and level for level in levels)
    if not (numeric or named):
        raise ProfileError(
            reader.source, f"{where}.levels", "levels must be all integers or all non-empty strings"
        )
    if len({str(level) for level in levels}) != len(levels):
        raise ProfileError(reader.source, f"{where}.levels", "levels must be distinct")
    unit = item.get("unit")
    if unit is not None and not isinstance(unit, str):
        raise ProfileError(reader.source, f"{where}.unit", "must be a string or null")
    win1 = item.get("win1", True)
    if not isinstance(win1, bool):
        raise ProfileError(reader.source, f"{where}.win1", "must be true or false")
    driven_by = item.get("driven_by", "both")
    if driven_by not in DRIVERS:
        raise ProfileError(reader.source, f"{where}.driven_by", f"must be one of {list(DRIVERS)}")
    name = reader.string(item, "name", where=where)
    return ParameterSpec(
        name=name,
        label=str(item.get("label", name)),
        unit=unit,
        levels=tuple(levels),
        win1=win1,
        driven_by=driven_by,
    )


def _parse_limit(
    reader: _Reader, top: Mapping[str, Any], parameters: Sequence[ParameterSpec]
) -> ExposureLimit:
    where = "exposure_limit"
    item = reader.mapping(top[where], where)
    numeric = {spec.name for spec in parameters if isinstance(spec.levels[0], int)}
    names = {}
    for key in ("exposure", "frequency"):
        value = reader.string(item, key, where=where)
        if value not in numeric:
            raise ProfileError(
                reader.source, f"{where}.{key}", f"'{value}' is not a numeric parameter"
            )
        names[key] = value
    margin = item.get("duty_margin")
    if isinstance(margin, bool) or not isinstance(margin, int | float) or not 0 < margin <= 1:
        raise ProfileError(reader.source, f"{where}.duty_margin", "must be a number in (0, 1]")
    if not math.isfinite(margin):
        raise ProfileError(reader.source, f"{where}.duty_margin", "must be finite")
    return ExposureLimit(names["exposure"], names["frequency"], float(margin))


def _parse_combination(
    reader: _Reader, raw: object, where: str, parameters: Sequence[ParameterSpec]
) -> Mapping[str, Level]:
    item = reader.mapping(raw, where)
    by_name = {spec.name: spec for spec in parameters}
    if not item:
        raise ProfileError(reader.source, where, "an empty combination would forbid everything")
    for key, value in item.items():
        if key not in by_name:
            raise ProfileError(reader.source, f"{where}.{key}", "not a parameter of this profile")
        if value not in by_name[key].levels:
            raise ProfileError(reader.source, f"{where}.{key}", f"{value!r} is not a level")
    return dict(item)


class _Reader:
    """Typed field access that reports the file and the field on failure."""

    def __init__(self, source: str) -> None:
        self.source = source

    def mapping(self, raw: object, where: str) -> dict[str, Any]:
        if not isinstance(raw, dict):
            raise ProfileError(self.source, where, "must be a JSON object")
        return raw

    def string(self, item: Mapping[str, Any], key: str, where: str | None = None) -> str:
        value = item.get(key)
        if not isinstance(value, str) or not value.strip():
            raise ProfileError(self.source, self._field(where, key), "must be a non-empty string")
        return value

    def sequence(
        self,
        item: Mapping[str, Any],
        key: str,
        *,
        nonempty: bool = False,
        required: bool = True,
        where: str | None = None,
    ) -> list[Any]:
        if key not in item and not required:
            return []
        value = item.get(key)
        if not isinstance(value, list) or (nonempty and not value):
            kind = "a non-empty list" if nonempty else "a list"
            raise ProfileError(self.source, self._field(where, key), f"must be {kind}")
        return value

    @staticmethod
    def _field(where: str | None, key: str) -> str:
        return key if where is None else f"{where}.{key}"
