import json
from pathlib import Path
from typing import Any

import pytest
from PIL import Image

from scanhd.dataset import FIELDS, read_dataset
from scanhd.errors import DatasetError
from scanhd.profile import SensorProfile


def _line(index: int, **changes: Any) -> dict[str, Any]:
    record: dict[str, Any] = {
        "id": f"s{index}",
        "image": f"images/{index}.png",
        "instruction": "check the solder joints up close",
        "parameters": {
            "sampling_frequency": 1000,
            "measurement_range_x": "quarter",
            "exposure_time": 120,
            "cmos_dynamic_range": 9,
            "light_intensity": "normal",
        },
        "slots": {
            "task": "local_detail",
            "coverage": "local",
            "target": "solder joints",
            "detail": "fine",
        },
        "object": "pcb_green",
        "category": "pcb",
        "surface": "mixed",
        "position": "p0",
        "rotation": "r0",
        "lighting": "full",
        "key": f"k{index // 2}",
    }
    record.update(changes)
    return record


def _write(root: Path, lines: list[Any]) -> Path:
    (root / "images").mkdir(parents=True, exist_ok=True)
    for index in range(len(lines)):
        Image.new("RGB", (8, 8)).save(root / "images" / f"{index}.png")
    text = "\n".join(line if isinstance(line, str) else json.dumps(line) for line in lines)
    (root / "manifest.jsonl").write_text(text + "\n")
    return root


def test_reads_samples_with_targets_and_hash(tmp_path: Path, profile: SensorProfile) -> None:
    root = _write(
        tmp_path,
        [_line(0), _line(1, parameters={**_line(1)["parameters"], "sampling_frequency": 100})],
    )
    dataset = read_dataset(root, profile)
    assert len(dataset) == 2
    assert dataset.targets.tolist() == [[2, 2, 1, 2, 1], [0, 2, 1, 2, 1]]
    assert dataset.samples[0].image == (root / "images/0.png").resolve()
    assert dataset.column("key") == ["k0", "k0"]
    assert len(dataset.content_hash) == 64
    assert list(dataset.samples[0].to_json(root.resolve())) == list(FIELDS)
    assert dataset.samples[0].size is None


def test_the_size_is_optional_and_round_trips(tmp_path: Path, profile: SensorProfile) -> None:
    root = _write(tmp_path, [_line(0, size="small"), _line(1)])
    dataset = read_dataset(root, profile)
    assert [sample.size for sample in dataset] == ["small", None]
    assert dataset.samples[0].to_json(root.resolve())["size"] == "small"
    assert "size" not in dataset.samples[1].to_json(root.resolve())


@pytest.mark.parametrize(
    ("bad", "fragment"),
    [
        ("{not json", "line 2: not valid JSON"),
        ("[1, 2]", "line 2: a line must be a JSON object"),
        (
            {k: v for k, v in _line(1).items() if k != "lighting"},
            "line 2: field 'lighting': missing",
        ),
        (_line(1, colour="red"), "line 2: field 'colour': not a field"),
        (_line(1, instruction="   "), "line 2: field 'instruction': the instruction is empty"),
        (
            _line(1, parameters={**_line(1)["parameters"], "exposure_time": 480}),
            "line 2: field 'parameters.exposure_time': exposure_time: 480 us is not a level",
        ),
        (
            _line(1, slots={"task": "metrology", "coverage": "local", "target": "x"}),
            "line 2: field 'slots.detail'",
        ),
        (_line(1, image="images/absent.png"), "line 2: field 'image': no such file"),
        (_line(1, image="../outside.png"), "line 2: field 'image': must stay inside"),
        (_line(1, id="s0"), "line 2: field 'id': duplicate id, first on line 1"),
        (_line(1, key=""), "line 2: field 'key': must be a non-empty string"),
        (_line(1, size=" "), "line 2: field 'size': must be a non-empty string"),
        (_line(1, size=3), "line 2: field 'size': must be a non-empty string"),
    ],
)
def test_bad_lines_name_file_line_and_field(
    tmp_path: Path, profile: SensorProfile, bad: Any, fragment: str
) -> None:
    root = _write(tmp_path, [_line(0), bad])
    with pytest.raises(DatasetError) as caught:
        read_dataset(root, profile)
    assert str(root / "manifest.jsonl") in str(caught.value)
    assert fragment in str(caught.value)


def test_missing_manifest_and_directory(tmp_path: Path, profile: SensorProfile) -> None:
    with pytest.raises(DatasetError, match="no such data directory"):
        read_dataset(tmp_path / "absent", profile)
    with pytest.raises(DatasetError, match=r"missing: a data directory needs a manifest\.jsonl"):
        read_dataset(tmp_path, profile)
    (tmp_path / "manifest.jsonl").write_text("\n\n")
    with pytest.raises(DatasetError, match="has no samples"):
        read_dataset(tmp_path, profile)
