import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from scanhd.dataset import read_dataset
from scanhd.errors import DatasetError
from scanhd.evaluation.protocol import (
    CHOICES,
    EvaluationConfig,
    Run,
    _plan,
    split_rows,
    summarise,
)
from scanhd.profile import SensorProfile
from scanhd.training import TrainingConfig


def _world(root: Path, lightings: tuple[str, ...], keys: int = 6) -> Path:
    (root / "images").mkdir(parents=True)
    Image.new("RGB", (4, 4)).save(root / "images" / "x.png")
    lines = []
    for key in range(keys):
        for position in ("p0", "p1", "p2"):
            for lighting in lightings:
                lines.append(
                    {
                        "id": f"k{key}-{position}-{lighting}",
                        "image": "images/x.png",
                        "instruction": f"outline part {key}",
                        "parameters": {
                            "sampling_frequency": 100,
                            "measurement_range_x": "full",
                            "exposure_time": 120,
                            "cmos_dynamic_range": 1,
                            "light_intensity": "normal",
                        },
                        "slots": {
                            "task": "global_outline",
                            "coverage": "global",
                            "target": "whole object",
                            "detail": "coarse",
                        },
                        "object": "gauge_block_ceramic",
                        "category": "calibration",
                        "surface": "neutral",
                        "position": position,
                        "rotation": "r0",
                        "lighting": lighting,
                        "key": f"k{key}",
                    }
                )
    (root / "manifest.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    return root


def test_cross_splits_hold_out_a_factor_level_and_keys(
    tmp_path: Path, profile: SensorProfile
) -> None:
    dataset = read_dataset(_world(tmp_path, ("full", "side", "dark")), profile)
    held = set()
    for seed in range(3):
        train, test = split_rows(dataset, "lighting", seed, 0.34)
        train_keys = {dataset.samples[i].key for i in train}
        test_keys = {dataset.samples[i].key for i in test}
        assert train_keys.isdisjoint(test_keys)
        (level,) = {dataset.samples[i].lighting for i in test}
        assert level not in {dataset.samples[i].lighting for i in train}
        held.add(level)
    assert held == {"full", "side", "dark"}  # the held-out level rotates with the seed


def test_a_split_with_an_empty_side_is_refused(tmp_path: Path, profile: SensorProfile) -> None:
    dataset = read_dataset(_world(tmp_path, ("full",)), profile)
    with pytest.raises(DatasetError, match="every sample has lighting 'full'") as caught:
        split_rows(dataset, "lighting", 0, 0.2)
    assert str(tmp_path / "manifest.jsonl") in str(caught.value)
    single = read_dataset(_world(tmp_path / "one", ("full", "dark"), keys=1), profile)
    with pytest.raises(DatasetError, match="two distinct keys"):
        split_rows(single, "row", 0, 0.2)


def test_summarise_gives_mean_and_std_over_seeds(profile: SensorProfile) -> None:
    def run(exact: float) -> Run:
        metrics = {
            name: {
                "exact": exact,
                "win1": None if name == "measurement_range_x" else 100.0,
                "f1": exact,
            }
            for name in (*profile.names, "average")
        }
        metrics["all_five"] = {"exact": exact, "win1": exact, "f1": None}
        return Run(metrics, train_s=2.0, infer_ms=0.5, predictions=np.zeros((1, 5), np.int64))

    summary = summarise([run(60.0), run(80.0)])
    assert summary["exposure_time"]["exact"] == [70.0, 10.0]
    assert summary["measurement_range_x"]["win1"] is None
    assert "f1" not in summary["all_five"]
    assert summary["train_s"] == [2.0, 0.0]


def test_every_choice_changes_one_default_and_is_fitted_each_seed() -> None:
    defaults = asdict(TrainingConfig())
    for changes in CHOICES.values():
        assert all(name in defaults and defaults[name] != v for name, v in changes.items())
        assert len(changes) == 1
    plan = list(_plan(EvaluationConfig(seeds=2)))
    fitted = [(seed, detail) for kind, _, seed, _, detail in plan if kind == "choice"]
    # The default is fitted on the same validation keys, beside its alternatives.
    assert fitted == [(seed, choice) for seed in range(2) for choice in ("default", *CHOICES)]
