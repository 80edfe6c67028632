"""Checks on free-text input shared by every entry point."""

from __future__ import annotations

from scanhd.errors import InstructionError

MAX_INSTRUCTION_CHARS = 1000


def check_instruction(value: object) -> str:
    """Return the instruction stripped of surrounding white space, or raise.

    An instruction is text of 1 to 1000 characters with at least one letter; anything else is
    refused rather than guessed at.
    """
    if not isinstance(value, str):
        raise InstructionError(f"the instruction must be text, not {type(value).__name__}")
    text = value.strip()
    if not text:
        raise InstructionError("the instruction is empty")
    if len(text) > MAX_INSTRUCTION_CHARS:
        raise InstructionError(
            f"the instruction has {len(text)} characters; "
            f"at most {MAX_INSTRUCTION_CHARS} are allowed"
        )
    if not any(character.isalpha() for character in text):
        raise InstructionError("the instruction has no letter in it")
    return text
