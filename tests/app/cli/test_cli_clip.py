"""The CLIP encoder through the command line: train, recommend, and refuse foreign weights."""

import json
from pathlib import Path

import pytest

from app.cli.main import main
from scanhd import artifact
from tests.tiny_clip import save_tiny_clip_weights, tiny_clip_config


@pytest.fixture(scope="module")
def clip_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("clip")
    config = folder / "scanhd-cli-tiny-vit.json"
    config.write_text(json.dumps(tiny_clip_config()))
    return {
        "config": config,
        "weights": save_tiny_clip_weights(config, folder / "tiny.pt", seed=0),
        "other": save_tiny_clip_weights(config, folder / "other.pt", seed=1),
    }


def test_clip_model_trains_recommends_and_refuses_other_weights(
    clip_files: dict[str, Path],
    small_world: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    model = tmp_path / "clip.scanhd"
    options = ["--clip-model", str(clip_files["config"]), "--data-dir", str(tmp_path / "data")]
    assert (
        main(
            [
                "train",
                "--data",
                str(small_world),
                "--out",
                str(model),
                "--encoder",
                "clip",
                "--dim",
                "2048",
                "--epochs",
                "3",
                "--quiet",
                "--clip-checkpoint",
                str(clip_files["weights"]),
                *options,
            ]
        )
        == 0
    )
    manifest = artifact.load(model).manifest
    assert manifest["encoder"]["name"] == "clip"
    assert manifest["dimensions"]["image"] == manifest["dimensions"]["text"] == 32
    capsys.readouterr()

    photo = next((small_world / "images").rglob("*.jpg"))
    request = [
        "recommend",
        "--model",
        str(model),
        "--image",
        str(photo),
        "--instruction",
        "check the solder joints up close",
    ]
    assert main([*request, "--clip-checkpoint", str(clip_files["weights"]), *options]) == 0
    assert json.loads(capsys.readouterr().out)["model_version"] == manifest["version"]

    assert main([*request, "--clip-checkpoint", str(clip_files["other"]), *options]) == 1
    assert "was trained with encoder clip" in capsys.readouterr().err
