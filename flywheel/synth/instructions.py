"""Natural-language inspection instructions realised from intent slots.

An instruction says what to inspect and how closely, never how to set the scanner. The words
are chosen so a reader can recover the intent: the detail level from the task wording (outline
words, close-look words, measuring words, alignment words) and the coverage from the target
phrase (``whole``/``entire``/``complete`` for global scans, a bare region for local ones). The
phrase banks below keep those cue families apart; context and politeness words carry none.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from flywheel.knowledge import Coverage, Slots, Task, is_generic_target


@dataclass(frozen=True)
class _Wording:
    """How one kind of task is said: imperative, first-person and terse operator forms.

    ``{the}`` is the target with its determiner ("the solder joints"), ``{bare}`` without it.
    """

    imperative: tuple[str, ...]
    statement: tuple[str, ...]
    terse: tuple[str, ...]


_COARSE = _Wording(
    imperative=(
        "get a quick outline of {the}",
        "scan {the} at a glance",
        "capture the rough shape of {the}",
        "do a quick pass over {the}, shape only",
        "grab a coarse outline of {the}",
        "trace the rough silhouette of {the}",
        "give me a quick outline of {the}",
    ),
    statement=(
        "a quick outline of {the} is enough",
        "I want the rough shape of {the}, nothing more",
        "I want a coarse outline of {the}",
    ),
    terse=(
        "{bare}, quick outline",
        "{bare}: rough shape",
        "quick outline - {bare}",
        "{bare} at a glance",
    ),
)

_FINE = _Wording(
    imperative=(
        "check {the} up close",
        "take a close look at {the}",
        "inspect {the} in fine detail",
        "scan {the} closely for tiny defects",
        "look over {the} up close for scratches and dents",
        "get a detailed scan of {the}",
        "examine {the} closely, every small flaw counts",
    ),
    statement=(
        "I want to see every small flaw on {the}",
        "I need a close, detailed look at {the}",
        "we need fine detail on {the}",
    ),
    terse=(
        "{bare}, close look",
        "{bare} - fine detail",
        "fine detail on {the}",
        "{bare} up close",
    ),
)

_MEASURE = _Wording(
    imperative=(
        "measure {the} precisely",
        "take accurate dimensions of {the}",
        "get exact measurements of {the}",
        "measure the width and depth of {the} accurately",
        "check {the} against the drawing tolerances",
        "measure {the} to tolerance",
    ),
    statement=(
        "I need precise dimensions for {the}",
        "we need exact measurements of {the}",
    ),
    terse=(
        "{bare}: precise measurement",
        "measure {bare}, tight tolerance",
        "{bare} - exact dimensions",
    ),
)

_REGISTER = _Wording(
    imperative=(
        "scan {the} for registration",
        "capture {the} so it can be aligned to the reference model",
        "do a registration scan of {the}",
        "scan {the} for alignment with the previous scan",
        "register {the} against the CAD model",
        "capture {the} for alignment with the master part",
    ),
    statement=(
        "I need {the} registered to the reference scan",
        "we have to align {the} with the CAD model",
    ),
    terse=("{bare}, registration pass", "align {bare} to reference", "{bare} - registration scan"),
)

_WORDING: Mapping[Task, _Wording] = {
    Task.GLOBAL_OUTLINE: _COARSE,
    Task.LOCAL_OUTLINE: _COARSE,
    Task.GLOBAL_DETAIL: _FINE,
    Task.LOCAL_DETAIL: _FINE,
    Task.METROLOGY: _MEASURE,
    Task.REGISTRATION: _REGISTER,
}

_WHOLE = ("whole thing", "entire part", "whole piece", "complete part", "entire object")
_WHOLE_NAMED = ("whole {o}", "entire {o}", "complete {o}")
_GENERIC_REGIONS: Mapping[tuple[str, Coverage], tuple[str, ...]] = {
    ("top surface", Coverage.GLOBAL): (
        "entire top surface",
        "whole top side",
        "complete upper surface",
    ),
    ("top surface", Coverage.LOCAL): ("top surface", "top side", "upper surface"),
    ("outer contour", Coverage.GLOBAL): (
        "entire outer contour",
        "whole perimeter",
        "complete outer boundary",
    ),
    ("outer contour", Coverage.LOCAL): ("outer contour", "perimeter", "outer boundary"),
}
_NAMED_REGION = ("{t} on the {o}", "{t} of the {o}")

_COMMA_LEADS = ("on the {o}, ", "for the {o}, ")
_COLON_LEAD = "{o}: "
_REQUESTS = ("please ", "could you ", "can you ", "would you ", "I need you to ", "go ahead and ")
_QUESTIONS = frozenset({"could you ", "can you ", "would you "})
_THANKS = (", please", ", thanks", ". Thank you")
_CONTEXT_LEADS = (
    "Before shipping, ",
    "Customer complaint: ",
    "After rework, ",
    "Incoming inspection: ",
    "For the QA report, ",
    "Returned unit: ",
)
_CONTEXT_TAILS = (
    " before shipping",
    " for the customer complaint",
    " after rework",
    " as part of incoming inspection",
    " for the QA report",
    " before it goes back on the line",
    " for the audit",
)


def compose_instruction(
    slots: Slots, rng: np.random.Generator, *, object_name: str | None = None
) -> str:
    """One natural-language realisation of ``slots``, drawn with ``rng``.

    With ``object_name`` the object is named (inside the target phrase or as a lead-in);
    without it the instruction names only the region, so a generic target needs the photo.
    Raises ``ValueError`` for a local task on the whole object, which no wording can make
    local.
    """
    wording = _WORDING[slots.task]
    style = rng.random()
    terse = style < 0.25
    named_in_phrase = object_name is not None and (terse or rng.random() < 0.5)
    bare, the = _target_phrase(slots, object_name if named_in_phrase else None, rng)
    if terse:
        text = _pick(rng, wording.terse).format(bare=bare, the=the)
        if rng.random() < 0.3:
            text += _pick(rng, _CONTEXT_TAILS)
        return _capitalise(text)

    imperative = style < 0.8
    templates = wording.imperative if imperative else wording.statement
    core = _pick(rng, templates).format(bare=bare, the=the)
    request = _pick(rng, _REQUESTS) if imperative and rng.random() < 0.55 else ""
    context_lead, context_tail = "", ""
    if rng.random() < 0.35:
        if rng.random() < 0.5:
            context_lead = _pick(rng, _CONTEXT_LEADS)
        else:
            context_tail = _pick(rng, _CONTEXT_TAILS)
    object_lead = ""
    if object_name is not None and not named_in_phrase:
        leads = _COMMA_LEADS if context_lead else (*_COMMA_LEADS, _COLON_LEAD)
        object_lead = _pick(rng, leads).format(o=object_name)
    text = _capitalise(context_lead + object_lead + request + core + context_tail)
    if request in _QUESTIONS:
        return text + "?"
    if rng.random() < 0.2:
        text += _pick(rng, _THANKS)
    return text + ("." if rng.random() < 0.8 else "")


def _target_phrase(
    slots: Slots, object_name: str | None, rng: np.random.Generator
) -> tuple[str, str]:
    """The target as a noun phrase, bare and with its determiner.

    Global phrases carry a whole/entire/complete/all qualifier; local ones never do.
    """
    bare = _region_phrase(slots, rng)
    if object_name is not None:
        if slots.target.strip().casefold() == "whole object":
            bare = _pick(rng, _WHOLE_NAMED).format(o=object_name)
        else:
            bare = _pick(rng, _NAMED_REGION).format(t=bare, o=object_name)
    if bare.startswith("all the "):
        return bare, "all of the " + bare.removeprefix("all the ")
    if slots.coverage is Coverage.LOCAL and rng.random() < 0.25:
        return bare, "just the " + bare
    return bare, "the " + bare


def _region_phrase(slots: Slots, rng: np.random.Generator) -> str:
    target = slots.target.strip()
    if target.casefold() == "whole object":
        if slots.coverage is Coverage.LOCAL:
            raise ValueError("a local task cannot be worded for the whole object")
        return _pick(rng, _WHOLE)
    if is_generic_target(target):
        return _pick(rng, _GENERIC_REGIONS[(target.casefold(), slots.coverage)])
    if slots.coverage is Coverage.LOCAL:
        return target
    if _is_plural(target):
        return "all the " + target
    return f"{_pick(rng, ('entire', 'whole'))} {target}"


def _is_plural(name: str) -> bool:
    return name.endswith("s") and not name.endswith("ss")


def _pick(rng: np.random.Generator, options: Sequence[str]) -> str:
    return options[int(rng.integers(len(options)))]


def _capitalise(text: str) -> str:
    """Upper-case the first letter only, so acronyms and names inside stay as written."""
    return text[:1].upper() + text[1:]
