"""The vocabulary of inspection intent: surface classes, tasks and the slot tuple.

Everything here is fixed by the knowledge base of the default world; the slot tuple is the
label every synthetic instance carries, so its values are kept as closed enumerations.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum


class Surface(StrEnum):
    """How a region returns the laser line; decides exposure, dynamic range and light."""

    SPECULAR = "specular"
    NEUTRAL = "neutral"
    DARK = "dark"
    MIXED = "mixed"


class Size(StrEnum):
    """Extent of a target region across the scan line; decides the local X range."""

    LARGE = "large"
    SMALL = "small"


class Coverage(StrEnum):
    """Whether the scan covers the whole object or one region of it."""

    GLOBAL = "global"
    LOCAL = "local"


class Detail(StrEnum):
    """How closely the scan must resolve the geometry; decides the sampling frequency."""

    COARSE = "coarse"
    FINE = "fine"
    PRECISE = "precise"


class Task(StrEnum):
    """The six inspection tasks of the taxonomy."""

    GLOBAL_OUTLINE = "global_outline"
    LOCAL_OUTLINE = "local_outline"
    GLOBAL_DETAIL = "global_detail"
    LOCAL_DETAIL = "local_detail"
    METROLOGY = "metrology"
    REGISTRATION = "registration"

    @property
    def coverage(self) -> Coverage:
        """The coverage every instance of this task has."""
        return _TASK_SCOPE[self][0]

    @property
    def detail(self) -> Detail:
        """The detail level every instance of this task has."""
        return _TASK_SCOPE[self][1]


_TASK_SCOPE: Mapping[Task, tuple[Coverage, Detail]] = {
    Task.GLOBAL_OUTLINE: (Coverage.GLOBAL, Detail.COARSE),
    Task.LOCAL_OUTLINE: (Coverage.LOCAL, Detail.COARSE),
    Task.GLOBAL_DETAIL: (Coverage.GLOBAL, Detail.FINE),
    Task.LOCAL_DETAIL: (Coverage.LOCAL, Detail.FINE),
    Task.METROLOGY: (Coverage.LOCAL, Detail.PRECISE),
    Task.REGISTRATION: (Coverage.GLOBAL, Detail.PRECISE),
}


@dataclass(frozen=True)
class Slots:
    """The canonical intent ``s = (task, coverage, target, detail)`` of one instruction.

    Coverage and detail follow from the task in the taxonomy; a tuple where they do not is not
    an intent of this world, so it is refused at construction rather than scored later.
    """

    task: Task
    coverage: Coverage
    target: str
    detail: Detail

    def __post_init__(self) -> None:
        if not self.target.strip():
            raise ValueError("the target slot must name a region")
        if (self.coverage, self.detail) != (self.task.coverage, self.task.detail):
            raise ValueError(
                f"task {self.task.value} has coverage {self.task.coverage.value} and detail "
                f"{self.task.detail.value}, not {self.coverage.value} and {self.detail.value}"
            )

    @classmethod
    def for_task(cls, task: Task, target: str) -> Slots:
        """The slots of ``task`` on ``target``, coverage and detail derived from the task."""
        return cls(task=task, coverage=task.coverage, target=target, detail=task.detail)

    @classmethod
    def from_dict(cls, raw: Mapping[str, object]) -> Slots:
        """Read the JSON form written by :meth:`as_dict`; unknown values raise ``ValueError``."""
        fields: dict[str, str] = {}
        for name in ("task", "coverage", "target", "detail"):
            value = raw.get(name)
            if not isinstance(value, str):
                raise ValueError(f"slot '{name}' must be a string, got {value!r}")
            fields[name] = value
        return cls(
            task=Task(fields["task"]),
            coverage=Coverage(fields["coverage"]),
            target=fields["target"],
            detail=Detail(fields["detail"]),
        )

    def as_dict(self) -> dict[str, str]:
        """The JSON form used in manifests."""
        return {
            "task": self.task.value,
            "coverage": self.coverage.value,
            "target": self.target,
            "detail": self.detail.value,
        }
