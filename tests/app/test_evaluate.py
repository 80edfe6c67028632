import json
import subprocess
import sys
from pathlib import Path

import pytest

from app.cli.main import main
from scanhd.baselines import BASELINES, candidates
from scanhd.evaluation import SPLITS
from scanhd.evaluation.methods import METHODS
from scanhd.profile import load_profile


@pytest.fixture(scope="module")
def quick_report(
    small_world: Path, data_dir: Path, tmp_path_factory: pytest.TempPathFactory
) -> Path:
    out = tmp_path_factory.mktemp("reports") / "quick"
    status = main(
        [
            "evaluate",
            "--quick",
            "--data",
            str(small_world),
            "--out",
            str(out),
            "--data-dir",
            str(data_dir),
            "--seeds",
            "2",
            "--jobs",
            "2",
            "--quiet",
        ]
    )
    assert status == 0
    return out


def test_report_json_has_every_split_method_and_metric(quick_report: Path) -> None:
    report = json.loads((quick_report / "report.json").read_text())
    names = [*load_profile().names, "average", "all_five"]
    for split in SPLITS:
        assert set(report["splits"][split]) == set(METHODS)
        for method in METHODS:
            entry = report["splits"][split][method]
            for name in names:
                exact = entry[name]["exact"]
                assert len(exact) == 2 and 0.0 <= exact[0] <= 100.0 and exact[1] >= 0.0
            assert entry["measurement_range_x"]["win1"] is None
            assert entry["exposure_time"]["win1"][0] >= entry["exposure_time"]["exact"][0]
            assert entry["train_s"][0] > 0.0 or method == "rule_lookup"
            assert entry["infer_ms"][0] >= 0.0
    assert set(report["bindings"]) == {"bundle", "hadamard", "both"}
    assert set(report["data_efficiency"]["scanhd"]) == {"0.5", "1"}
    assert report["seeds"] == 2


def test_markdown_tables_and_plots_are_written(quick_report: Path) -> None:
    text = (quick_report / "report.md").read_text()
    assert "## Table 1. Row-random split" in text
    assert "| scanhd |" in text and "| early_fusion |" in text
    for plot in ("data_efficiency.png", "per_object.png"):
        assert (quick_report / plot).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({plot})" in text


def test_evaluation_is_repeatable(
    quick_report: Path, small_world: Path, data_dir: Path, tmp_path: Path
) -> None:
    again = tmp_path / "again"
    arguments = [
        "evaluate",
        "--quick",
        "--data",
        str(small_world),
        "--out",
        str(again),
        "--data-dir",
        str(data_dir),
        "--seeds",
        "2",
        "--jobs",
        "1",
        "--quiet",
    ]
    # A fresh process, as a user runs it; this one has run the service tests before.
    command = f"from app.cli.main import main; raise SystemExit(main({arguments!r}))"
    assert subprocess.run([sys.executable, "-c", command], check=False).returncode == 0
    # Every fit in that one process instead of two workers: the same figures.
    first = json.loads((quick_report / "report.json").read_text())
    second = json.loads((again / "report.json").read_text())
    for split in SPLITS:
        for method in METHODS:
            assert (
                first["splits"][split][method]["average"]["exact"]
                == second["splits"][split][method]["average"]["exact"]
            ), (split, method)
    assert first["baseline_search"] == second["baseline_search"]


def test_each_baseline_is_fitted_with_the_values_best_on_validation(quick_report: Path) -> None:
    search = json.loads((quick_report / "report.json").read_text())["baseline_search"]
    assert set(search) == {name for name in BASELINES if len(candidates(name)) > 1}
    for name, entry in search.items():
        tried = [candidate["hyperparameters"] for candidate in entry["candidates"]]
        assert tried == candidates(name)
        assert len(entry["chosen"]) == 2 and all(choice in tried for choice in entry["chosen"])
    text = (quick_report / "report.md").read_text()
    assert "## Baseline hyperparameters (the same validation keys)" in text
    assert "| text_lr | c=10.0 |" in text


def test_missing_manifest_fails_without_a_partial_report(
    tmp_path: Path, data_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "report"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert (
        main(
            [
                "evaluate",
                "--quick",
                "--data",
                str(empty),
                "--out",
                str(out),
                "--data-dir",
                str(data_dir),
                "--quiet",
            ]
        )
        == 1
    )
    assert "manifest.jsonl: missing" in capsys.readouterr().err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["empty"]
