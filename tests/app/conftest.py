import json
from pathlib import Path
from typing import Any

import pytest

from app.cli.main import main


@pytest.fixture(scope="session")
def small_world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("world") / "small"
    assert main(["synth", "--out", str(out), "--small", "--seed", "3"]) == 0
    return out


@pytest.fixture(scope="session")
def data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("data")


@pytest.fixture(scope="session")
def small_model(
    small_world: Path, data_dir: Path, tmp_path_factory: pytest.TempPathFactory
) -> Path:
    model = tmp_path_factory.mktemp("models") / "small.scanhd"
    status = main(
        [
            "train",
            "--data",
            str(small_world),
            "--out",
            str(model),
            "--dim",
            "4096",
            "--epochs",
            "10",
            "--data-dir",
            str(data_dir),
            "--quiet",
        ]
    )
    assert status == 0
    return model


LINE_SCANNER = Path(__file__).parent / "profiles" / "line-scanner.json"
"""A second sensor profile: four parameters, other names and levels, ``exposure_time`` kept
with other levels."""

LINE_SCANNER_LABELS: dict[str, tuple[str, dict[Any, Any]]] = {
    "sampling_frequency": ("line_rate", {100: 200, 500: 800, 1000: 3200}),
    "measurement_range_x": (
        "field_of_view",
        {"full": "wide", "half": "narrow", "quarter": "narrow"},
    ),
    "exposure_time": ("exposure_time", {60: 30, 120: 90, 240: 270}),
    "light_intensity": ("laser_power", {"low": "low", "normal": "medium", "high": "high"}),
}
"""How the small world's labels become the line scanner's, level for level (its dynamic range
has no counterpart), so that a model trained on them has something to learn."""


@pytest.fixture(scope="session")
def line_scanner_world(small_world: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small world's photos and instructions labelled in the line scanner's parameters."""
    root = tmp_path_factory.mktemp("line-scanner") / "world"
    root.mkdir()
    (root / "images").symlink_to(small_world / "images")
    lines = []
    for line in (small_world / "manifest.jsonl").read_text(encoding="utf-8").splitlines():
        record = json.loads(line)
        record["parameters"] = {
            name: levels[record["parameters"][old]]
            for old, (name, levels) in LINE_SCANNER_LABELS.items()
        }
        lines.append(json.dumps(record))
    (root / "manifest.jsonl").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return root


@pytest.fixture(scope="session")
def line_scanner_model(
    line_scanner_world: Path, data_dir: Path, tmp_path_factory: pytest.TempPathFactory
) -> Path:
    model = tmp_path_factory.mktemp("models") / "line-scanner.scanhd"
    status = main(
        [
            "train",
            "--profile",
            str(LINE_SCANNER),
            "--data",
            str(line_scanner_world),
            "--out",
            str(model),
            "--dim",
            "4096",
            "--epochs",
            "10",
            "--data-dir",
            str(data_dir),
            "--quiet",
        ]
    )
    assert status == 0
    return model
