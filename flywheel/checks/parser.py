"""Reading the intent slots back out of an instruction, from the knowledge base's vocabulary.

The parser reads the text, not the generator: it finds the region the instruction names (an
object-specific target, a generic region, or the whole object), any object it names, whether
the region is qualified as a whole (``whole``/``entire``/``complete``/``all the``: a global
scan), and which family of words says how closely to scan:

- outline words (``outline``, ``at a glance``, ``rough shape``): coarse detail;
- close-look words (``up close``, ``fine detail``, ``closely``): fine detail;
- measuring words (``measure``, ``dimensions``, ``tolerance``): metrology, a local task;
- alignment words (``registration``, ``align``): registration, a global task.

Names are matched longest first and masked before the cue words are looked for, so a region
such as ``measuring jaws`` never reads as a measuring cue. Anything that does not resolve to
exactly one region and one family is unreadable, with the reason, never a guess.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import StrEnum

from flywheel.knowledge import OBJECTS, Coverage, Slots, Task, specific_target_names


class _Family(StrEnum):
    OUTLINE = "outline"
    CLOSE_LOOK = "close-look"
    MEASURING = "measuring"
    ALIGNMENT = "alignment"


_CUES: Mapping[_Family, tuple[str, ...]] = {
    _Family.OUTLINE: (
        "outline",
        "at a glance",
        "rough shape",
        "rough silhouette",
        "shape only",
        "quick pass",
        "coarse",
    ),
    _Family.CLOSE_LOOK: (
        "up close",
        "close look",
        "closely",
        "fine detail",
        "detailed",
        "small flaws?",
        "tiny defects?",
        "scratches",
    ),
    _Family.MEASURING: (
        "measure",
        "measurements?",
        "dimensions",
        "precisely",
        "precise",
        "accurate(?:ly)?",
        "exact",
        "tolerances?",
    ),
    _Family.ALIGNMENT: ("registration", "register(?:ed)?", "align(?:ed|ment)?"),
}

_WHOLE_NOUNS = ("thing", "part", "piece", "object")
"""Nouns that mean the whole object, but only after a whole-qualifier ("the entire part")."""

_GENERIC_PHRASES: Mapping[str, tuple[str, ...]] = {
    "top surface": ("top surface", "top side", "upper surface"),
    "outer contour": ("outer contour", "perimeter", "outer boundary"),
}

_QUALIFIED = re.compile(r"(?:\b(?:whole|entire|complete)|\ball(?: of)? the)\s+$")
"""A whole-qualifier right before a name: the scan covers all of that region."""


class _Kind(StrEnum):
    TARGET = "target"
    OBJECT = "object"
    WHOLE_NOUN = "whole noun"


@dataclass(frozen=True)
class _Name:
    kind: _Kind
    value: str
    """The canonical target name, or the object id."""


def _vocabulary() -> dict[str, _Name]:
    """Every phrase the parser knows, casefolded, with what it names."""
    names: dict[str, _Name] = {}
    for target in specific_target_names():
        names[target.casefold()] = _Name(_Kind.TARGET, target)
    for generic, phrases in _GENERIC_PHRASES.items():
        for phrase in phrases:
            names[phrase] = _Name(_Kind.TARGET, generic)
    for noun in _WHOLE_NOUNS:
        names[noun] = _Name(_Kind.WHOLE_NOUN, "whole object")
    for obj in OBJECTS:
        for spoken in obj.spoken_names:
            known = names.setdefault(spoken.casefold(), _Name(_Kind.OBJECT, obj.id))
            if known != _Name(_Kind.OBJECT, obj.id):
                raise ValueError(f"the name {spoken!r} is ambiguous in the knowledge base")
    return names


def _alternation(phrases: list[str]) -> re.Pattern[str]:
    """One pattern for ``phrases`` (regular expressions), whole words only, longest first."""
    ordered = sorted(phrases, key=len, reverse=True)
    return re.compile(r"(?<![\w-])(?:" + "|".join(ordered) + r")(?![\w-])")


_NAMES = _vocabulary()
_NAME_PATTERN = _alternation([re.escape(phrase) for phrase in _NAMES])
_CUE_PATTERNS = {family: _alternation(list(cues)) for family, cues in _CUES.items()}


@dataclass(frozen=True)
class ParsedInstruction:
    """What an instruction expresses: its intent slots and the object it names, if any."""

    slots: Slots
    object_id: str | None


@dataclass(frozen=True)
class Unreadable:
    """An instruction the parser cannot read, with a reason a person can act on."""

    reason: str


def parse_instruction(text: str) -> ParsedInstruction | Unreadable:
    """The intent slots ``text`` expresses, or why they cannot be read from it."""
    lowered = " ".join(text.casefold().split())
    targets: dict[str, None] = {}
    objects: dict[str, None] = {}
    global_scope = False
    masked = lowered
    for match in _NAME_PATTERN.finditer(lowered):
        name = _NAMES[match.group()]
        qualified = bool(_QUALIFIED.search(lowered[: match.start()]))
        masked = masked[: match.start()] + " " * len(match.group()) + masked[match.end() :]
        if name.kind is _Kind.OBJECT:
            objects.setdefault(name.value, None)
            if qualified:
                targets.setdefault("whole object", None)
                global_scope = True
        elif name.kind is _Kind.TARGET or qualified:
            targets.setdefault(name.value, None)
            global_scope = global_scope or qualified
    if not targets:
        return Unreadable("names no region to inspect that the knowledge base knows")
    if len(targets) > 1:
        return Unreadable(f"names several regions ({_listing(targets)}); ask for one")
    if len(objects) > 1:
        return Unreadable(f"names several objects ({_listing(objects)})")
    families = [family for family, cue in _CUE_PATTERNS.items() if cue.search(masked)]
    if not families:
        return Unreadable(
            "has no words saying how closely to scan (an outline, a close look, "
            "a measurement or an alignment)"
        )
    if len(families) > 1:
        return Unreadable(f"mixes {_listing(families)} words; the detail is ambiguous")
    coverage = Coverage.GLOBAL if global_scope else Coverage.LOCAL
    target = next(iter(targets))
    task = _TASKS.get((families[0], coverage))
    if task is None:
        scope = "a whole region" if global_scope else "a part of the object"
        return Unreadable(f"{families[0]} words cannot apply to {scope} ('{target}')")
    return ParsedInstruction(Slots.for_task(task, target), next(iter(objects), None))


_TASKS: Mapping[tuple[_Family, Coverage], Task] = {
    (_Family.OUTLINE, Coverage.GLOBAL): Task.GLOBAL_OUTLINE,
    (_Family.OUTLINE, Coverage.LOCAL): Task.LOCAL_OUTLINE,
    (_Family.CLOSE_LOOK, Coverage.GLOBAL): Task.GLOBAL_DETAIL,
    (_Family.CLOSE_LOOK, Coverage.LOCAL): Task.LOCAL_DETAIL,
    (_Family.MEASURING, Coverage.LOCAL): Task.METROLOGY,
    (_Family.ALIGNMENT, Coverage.GLOBAL): Task.REGISTRATION,
}
"""The task a cue family means at a coverage; measuring is local and alignment global."""


def _listing(items: Iterable[str]) -> str:
    return ", ".join(f"'{item}'" for item in items)
