from pathlib import Path

import pytest

from app.cli import main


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
