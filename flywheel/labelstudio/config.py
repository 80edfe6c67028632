"""The labelling config: one Choices group per sensor parameter, the decision and the feedback.

Every control points at the photo (``toName``); the Choice values are the profile's levels as
strings (``"500"``, ``"half"``), which ``annotations`` maps back to the typed levels.
"""

from __future__ import annotations

from xml.etree.ElementTree import Element, SubElement, indent, tostring

from flywheel.errors import InvalidInputError
from flywheel.store.vocabulary import Decision, FeedbackCriterion
from scanhd.profile import SensorProfile

IMAGE = "photo"
INSTRUCTION = "instruction"
CHECKS = "checks"
DECISION = "decision"
CORRECTED_INSTRUCTION = "corrected_instruction"
CRITERION = "criterion"
NOTE = "note"

CHOICES, TEXTAREA = "choices", "textarea"
"""The result ``type`` of each kind of control."""

FIXED_CONTROLS = {
    DECISION: CHOICES,
    CORRECTED_INSTRUCTION: TEXTAREA,
    CRITERION: CHOICES,
    NOTE: TEXTAREA,
}


def controls(profile: SensorProfile) -> dict[str, str]:
    """Every control of the config with its result type: the parameters, then the fixed ones."""
    clash = sorted(set(profile.names) & {IMAGE, INSTRUCTION, CHECKS, *FIXED_CONTROLS})
    if clash:
        raise InvalidInputError(
            f"sensor profile parameter '{clash[0]}' has the name of a fixed Label Studio tag"
        )
    return {**dict.fromkeys(profile.names, CHOICES), **FIXED_CONTROLS}


def labelling_config(profile: SensorProfile) -> str:
    """The Label Studio XML for reviewing queue items under ``profile``."""
    controls(profile)
    view = Element("View")
    SubElement(view, "Image", name=IMAGE, value=f"${IMAGE}")
    SubElement(view, "Header", value="Instruction")
    SubElement(view, "Text", name=INSTRUCTION, value=f"${INSTRUCTION}")
    SubElement(view, "Header", value="Why this item is here")
    SubElement(view, "Text", name=CHECKS, value=f"${CHECKS}")
    for spec in profile.parameters:
        unit = f" ({spec.unit})" if spec.unit else ""
        SubElement(view, "Header", value=f"{spec.label}{unit}")
        _choices(view, spec.name, spec.keys, required=True)
    SubElement(view, "Header", value="Decision (leave empty: accept if unchanged, else revise)")
    _choices(view, DECISION, tuple(Decision))
    SubElement(view, "Header", value="Corrected instruction (only to change it)")
    _textarea(view, CORRECTED_INSTRUCTION, rows=2)
    SubElement(view, "Header", value="Feedback: which criterion was wrong, and a note")
    _choices(view, CRITERION, tuple(FeedbackCriterion))
    _textarea(view, NOTE, rows=3)
    indent(view)
    return tostring(view, encoding="unicode") + "\n"


def _choices(view: Element, name: str, values: tuple[str, ...], *, required: bool = False) -> None:
    attributes = {"name": name, "toName": IMAGE, "choice": "single", "showInline": "true"}
    if required:
        attributes["required"] = "true"
    group = SubElement(view, "Choices", attributes)
    for value in values:
        SubElement(group, "Choice", value=value)


def _textarea(view: Element, name: str, *, rows: int) -> None:
    SubElement(view, "TextArea", name=name, toName=IMAGE, rows=str(rows), maxSubmissions="1")
