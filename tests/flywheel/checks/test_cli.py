"""``scanhd check``: a summary per criterion, a report file, clear errors for bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.cli.main import main
from scanhd.dataset import MANIFEST


@pytest.fixture(autouse=True)
def data_dir(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Settings point the embedding cache into a scratch directory."""
    directory = tmp_path_factory.mktemp("data")
    monkeypatch.setenv("SCANHD_DATA_DIR", str(directory))
    return directory


def _copy_with_edit(world: Path, target: Path, line: int, edit: str | None) -> Path:
    """The world's manifest with line ``line`` edited (or replaced), photos linked."""
    target.mkdir()
    (target / "images").symlink_to(world / "images")
    lines = (world / MANIFEST).read_text(encoding="utf-8").splitlines()
    if edit is None:
        record = json.loads(lines[line - 1])
        record["parameters"]["exposure_time"] = 480
        lines[line - 1] = json.dumps(record)
    else:
        lines[line - 1] = edit
    (target / MANIFEST).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return target


@pytest.mark.slow
def test_check_prints_a_summary_and_writes_every_sample_with_off_profile_values_as_failures(
    small_world: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = _copy_with_edit(small_world, tmp_path / "world", 3, None)
    out = tmp_path / "report.json"
    assert main(["check", "--data", str(data), "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "486 samples" in printed
    for name in ("instruction", "appearance", "cross_view", "physical", "label_error", "knowledge"):
        assert f"\n{name} " in printed
    assert "1 x value not a level of the profile" in printed
    report = json.loads(out.read_text(encoding="utf-8"))
    assert report["samples"] == len(report["reports"]) == 486
    assert report["summary"]["physical"]["failed"] == 1
    third = report["reports"][2]
    physical = next(check for check in third["checks"] if check["name"] == "physical")
    assert not physical["passed"] and "480 us is not a level" in physical["reason"]


def test_a_missing_manifest_is_an_error_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["check", "--data", str(tmp_path), "--quiet"]) == 1
    error = capsys.readouterr().err
    assert f"{tmp_path / MANIFEST}: missing" in error


def test_a_malformed_manifest_line_is_an_error_naming_file_and_line(
    small_world: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = _copy_with_edit(small_world, tmp_path / "world", 2, '{"id": "x"')
    out = tmp_path / "report.json"
    assert main(["check", "--data", str(data), "--out", str(out), "--quiet"]) == 1
    error = capsys.readouterr().err
    assert f"{data.resolve() / MANIFEST}, line 2: not valid JSON" in error
    assert not out.exists()
