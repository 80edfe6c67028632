"""One small world per test session: rendering it is the expensive part of these tests."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

from flywheel.synth.world import MANIFEST, generate_world

SCANNER_WORDS = re.compile(
    r"\bk?hz\b|hertz|exposure|micro-?seconds?|µs|\d+\s*us\b|dynamic range|light intensity"
    r"|intensity|sampling|frequency|cmos|\bgain\b|laser power|\brange\b|shutter|\bhalf\b"
    r"|\bquarter\b|\b(60|100|120|240|500|1000)\b",
    re.IGNORECASE,
)
"""Words that would name a scanner setting or one of its level values."""


@pytest.fixture(scope="session")
def small_world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small world of seed 0, rendered once with the default two workers."""
    return generate_world(tmp_path_factory.mktemp("worlds") / "small", size="small", progress=False)


def read_manifest(world: Path) -> list[dict[str, Any]]:
    """The manifest records of a generated world, in file order."""
    lines = (world / MANIFEST).read_text(encoding="utf-8").splitlines()
    return [json.loads(line) for line in lines]


@pytest.fixture(scope="session")
def small_records(small_world: Path) -> list[dict[str, Any]]:
    return read_manifest(small_world)
