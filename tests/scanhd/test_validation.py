import pytest

from scanhd.errors import InstructionError
from scanhd.validation import check_instruction


def test_instruction_is_stripped_and_kept() -> None:
    assert check_instruction("  check the solder joints up close \n") == (
        "check the solder joints up close"
    )


@pytest.mark.parametrize(
    ("value", "fragment"),
    [
        ("", "empty"),
        ("   \t", "empty"),
        ("12345 !!", "no letter"),
        ("x" * 1001, "at most 1000"),
        (42, "must be text"),
    ],
)
def test_bad_instructions_are_refused(value: object, fragment: str) -> None:
    with pytest.raises(InstructionError, match=fragment):
        check_instruction(value)
