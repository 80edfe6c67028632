import json
import shutil
from dataclasses import asdict, fields
from pathlib import Path

import pytest

from app.cli.main import main
from scanhd import artifact
from scanhd.hyperparameters import Hyperparameters
from scanhd.profile import load_profile
from scanhd.training import TrainingConfig


def _manifest(world: Path) -> list[dict[str, object]]:
    return [json.loads(line) for line in (world / "manifest.jsonl").read_text().splitlines()]


def _recommend_batch(model: Path, requests: Path, out: Path) -> int:
    return main(
        ["recommend", "--model", str(model), "--batch", str(requests), "--output", str(out)]
    )


def test_train_writes_a_described_model(small_model: Path, small_world: Path) -> None:
    loaded = artifact.load(small_model)
    manifest = loaded.manifest
    assert manifest["encoder"]["name"] == "lite"
    assert manifest["training"]["samples"] == len(_manifest(small_world))
    assert manifest["dimensions"]["hypervector"] == 4096
    thresholds = manifest["metrics"]["review_thresholds"]
    assert set(thresholds) == set(load_profile().names)
    # Three held-out keys of the small world say little of quality (`make evaluate` measures
    # it); the figures must still describe them: one per parameter, their mean the average.
    validation = manifest["metrics"]["validation"]
    exact = [validation[name]["exact"] for name in load_profile().names]
    assert all(0.0 <= value <= 100.0 for value in exact)
    assert validation["average"]["exact"] == pytest.approx(sum(exact) / len(exact))


def test_recommend_prints_the_recommendation_json(
    small_model: Path, small_world: Path, data_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    line = _manifest(small_world)[0]
    status = main(
        [
            "recommend",
            "--model",
            str(small_model),
            "--image",
            str(small_world / str(line["image"])),
            "--instruction",
            str(line["instruction"]),
        ]
    )
    assert status == 0
    document = json.loads(capsys.readouterr().out)
    assert document["model_version"] == artifact.load(small_model).version
    assert set(document) == {"model_version", "parameters", "review_recommended"}
    profile = load_profile()
    for name in profile.names:
        choice = document["parameters"][name]
        assert choice["value"] in profile.spec(name).levels
        assert list(choice["scores"]) == list(profile.spec(name).keys)
        assert choice["margin"] >= 0


def test_batch_answers_every_request_in_order(
    small_model: Path, small_world: Path, tmp_path: Path
) -> None:
    lines = _manifest(small_world)[:6]
    requests = tmp_path / "requests.jsonl"
    requests.write_text(
        "".join(
            json.dumps(
                {"image": str(small_world / str(r["image"])), "instruction": r["instruction"]}
            )
            + "\n"
            for r in lines
        )
    )
    out = tmp_path / "answers.jsonl"
    assert _recommend_batch(small_model, requests, out) == 0
    answers = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(answers) == 6
    # Each answer matches a single-request answer for the same input.
    single = tmp_path / "one.jsonl"
    single.write_text(requests.read_text().splitlines()[3] + "\n")
    one_out = tmp_path / "one_out.jsonl"
    assert _recommend_batch(small_model, single, one_out) == 0
    alone = json.loads(one_out.read_text())
    # Same answer; scores may differ in the last float digits between batch sizes (BLAS).
    assert alone["review_recommended"] == answers[3]["review_recommended"]
    for name, choice in alone["parameters"].items():
        assert choice["value"] == answers[3]["parameters"][name]["value"]
        assert choice["scores"] == pytest.approx(answers[3]["parameters"][name]["scores"], abs=1e-5)


def test_bad_batch_line_names_line_and_field_and_writes_nothing(
    small_model: Path, small_world: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    image = str(small_world / str(_manifest(small_world)[0]["image"]))
    requests = tmp_path / "requests.jsonl"
    requests.write_text(
        json.dumps({"image": image, "instruction": "outline it"})
        + "\n"
        + json.dumps({"image": image, "instruction": "   "})
        + "\n"
    )
    out = tmp_path / "answers.jsonl"
    assert _recommend_batch(small_model, requests, out) == 1
    error = capsys.readouterr().err
    assert "requests.jsonl, line 2: field 'instruction': the instruction is empty" in error
    assert not out.exists()


def test_corrupt_photo_is_a_clear_error(
    small_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = tmp_path / "broken.jpg"
    broken.write_bytes(b"\xff\xd8\xff\xe0 truncated")
    assert (
        main(
            [
                "recommend",
                "--model",
                str(small_model),
                "--image",
                str(broken),
                "--instruction",
                "scan the whole thing",
            ]
        )
        == 1
    )
    assert f"{broken}" in capsys.readouterr().err


def test_bad_manifest_fails_training_and_leaves_no_model(
    small_world: Path, data_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "images").symlink_to(small_world / "images")
    lines = (small_world / "manifest.jsonl").read_text().splitlines()
    record = json.loads(lines[4])
    record["parameters"]["exposure_time"] = 480
    lines[4] = json.dumps(record)
    (bad / "manifest.jsonl").write_text("\n".join(lines) + "\n")
    model = tmp_path / "model.scanhd"
    assert (
        main(
            [
                "train",
                "--data",
                str(bad),
                "--out",
                str(model),
                "--data-dir",
                str(data_dir),
                "--quiet",
            ]
        )
        == 1
    )
    error = capsys.readouterr().err
    assert "manifest.jsonl, line 5: field 'parameters.exposure_time'" in error
    assert "480 us is not a level" in error
    assert not model.exists()
    assert list(tmp_path.glob(".model.scanhd.*")) == []


def test_corrupt_photo_in_the_data_names_its_manifest_line(
    small_world: Path, data_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "data"
    shutil.copytree(small_world, copy)
    broken = json.loads((copy / "manifest.jsonl").read_text().splitlines()[7])["image"]
    (copy / broken).write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    model = tmp_path / "model.scanhd"
    status = main(
        ["train", "--data", str(copy), "--out", str(model), "--data-dir", str(data_dir), "--quiet"]
    )
    assert status == 1
    error = capsys.readouterr().err
    assert "manifest.jsonl, line 8: field 'image'" in error
    assert broken in error
    assert not model.exists()


def test_recommend_usage_errors_exit_2(small_model: Path) -> None:
    with pytest.raises(SystemExit) as caught:
        main(["recommend", "--model", str(small_model), "--image", "photo.jpg"])
    assert caught.value.code == 2


def test_train_has_one_option_per_training_setting_and_none_for_a_learning_rate(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as shown:
        main(["train", "--help"])
    assert shown.value.code == 0
    usage = " ".join(capsys.readouterr().out.split())
    for item in fields(TrainingConfig):
        assert f"--{item.name.replace('_', '-')}" in usage
        assert item.metadata["help"] in usage
    with pytest.raises(SystemExit) as refused:
        main(["train", "--out", "model.scanhd", "--learning-rate", "0.1"])
    assert refused.value.code == 2
    assert "unrecognized arguments: --learning-rate 0.1" in capsys.readouterr().err


def test_the_model_records_the_settings_it_was_trained_with(small_model: Path) -> None:
    manifest = artifact.load(small_model).manifest
    assert manifest["hyperparameters"] == Hyperparameters(dim=4096, epochs=10).to_json()
    assert manifest["metrics"]["config"] == asdict(TrainingConfig(dim=4096, epochs=10))


def test_every_training_option_reaches_the_model(
    small_world: Path, data_dir: Path, tmp_path: Path
) -> None:
    model = tmp_path / "model.scanhd"
    chosen = {
        "encoding": "projection",
        "dim": 1024,
        "epochs": 2,
        "batch_size": 8,
        "unimodal_share": 0.25,
        "image_offset": 0.0,
        "modalities": "text",
        "validation_share": 0.2,
        "review_precision": 0.9,
    }
    options = [f"--{name.replace('_', '-')}={value}" for name, value in chosen.items()]
    paths = ["--data", str(small_world), "--out", str(model), "--data-dir", str(data_dir)]
    assert main(["train", *paths, "--quiet", *options]) == 0
    manifest = artifact.load(model).manifest
    assert manifest["metrics"]["config"] == asdict(TrainingConfig(**chosen))  # type: ignore[arg-type]
    assert manifest["hyperparameters"] == TrainingConfig(**chosen).to_json()  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("option", "message"),
    [
        ("--batch-size=0", "batch_size must be at least 1, not 0"),
        ("--unimodal-share=1.5", "unimodal_share must lie in 0..1, not 1.5"),
        ("--validation-share=1", "validation_share must lie between 0 and 1, not 1.0"),
        ("--margin=-0.1", "margin must be 0 or more, not -0.1"),
    ],
)
def test_a_training_setting_out_of_range_is_a_usage_error(
    option: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as refused:
        main(
            ["train", "--out", str(tmp_path / "model.scanhd"), "--data-dir", str(tmp_path), option]
        )
    assert refused.value.code == 2
    assert f"train: {message}" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_train_and_import_refuse_a_dataset_of_one_key_by_name(
    small_world: Path,
    data_dir: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    # Training holds keys out to calibrate on and an import to score retrains: one key is a
    # dataset error naming the manifest, not a traceback.
    one_key = tmp_path / "one-key"
    one_key.mkdir()
    (one_key / "images").symlink_to(small_world / "images")
    lines = (small_world / "manifest.jsonl").read_text().splitlines()
    first = json.loads(lines[0])["key"]
    kept = [line for line in lines if json.loads(line)["key"] == first]
    (one_key / "manifest.jsonl").write_text("\n".join(kept) + "\n")
    model = tmp_path / "model.scanhd"
    arguments = ["--data", str(one_key), "--out", str(model), "--data-dir", str(data_dir)]
    assert main(["train", *arguments, "--quiet"]) == 1
    error = capsys.readouterr().err
    assert f"scanhd: error: {one_key / 'manifest.jsonl'}: training" in error
    assert "needs at least two distinct keys; the samples have 1" in error
    assert not model.exists()

    monkeypatch.setenv("SCANHD_DATABASE_URL", f"sqlite:///{tmp_path / 'scanhd.db'}")
    monkeypatch.setenv("SCANHD_DATA_DIR", str(data_dir))
    assert main(["db", "upgrade"]) == 0
    assert main(["import", "--data", str(one_key), "--quiet"]) == 1
    error = capsys.readouterr().err
    assert "an import (some keys are held out to score retrains) needs at least two" in error
    assert "Traceback" not in error
