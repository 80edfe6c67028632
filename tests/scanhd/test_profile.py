import json
from pathlib import Path

import pytest

from scanhd.errors import InvalidConfigurationError, ProfileError
from scanhd.profile import load_profile, parse_profile

VALID = {
    "sampling_frequency": 1000,
    "measurement_range_x": "quarter",
    "exposure_time": 240,
    "cmos_dynamic_range": 9,
    "light_intensity": "high",
}


def test_default_profile_matches_the_knowledge_base() -> None:
    profile = load_profile()
    assert profile.name == "keyence-ljx8200"
    assert profile.names == (
        "sampling_frequency",
        "measurement_range_x",
        "exposure_time",
        "cmos_dynamic_range",
        "light_intensity",
    )
    assert profile.spec("sampling_frequency").levels == (100, 500, 1000)
    assert profile.spec("measurement_range_x").levels == ("full", "half", "quarter")
    assert profile.spec("exposure_time").levels == (60, 120, 240)
    assert profile.spec("cmos_dynamic_range").levels == (1, 5, 9)
    assert profile.spec("light_intensity").levels == ("low", "normal", "high")
    assert [spec.win1 for spec in profile.parameters] == [True, False, True, True, True]
    assert [spec.driven_by for spec in profile.parameters] == [
        "instruction",
        "instruction",
        "observation",
        "both",
        "observation",
    ]
    assert profile.spec("exposure_time").unit == "us"


def test_every_one_of_the_243_combinations_is_valid() -> None:
    import itertools

    profile = load_profile()
    combos = list(itertools.product(*(spec.levels for spec in profile.parameters)))
    assert len(combos) == 243
    for combo in combos:
        indices = profile.encode(dict(zip(profile.names, combo, strict=True)))
        assert profile.decode(indices) == dict(zip(profile.names, combo, strict=True))


@pytest.mark.parametrize(
    ("field", "value", "fragment"),
    [
        ("exposure_time", 480, "not a level"),
        ("exposure_time", 119.5, "not a level"),
        ("exposure_time", "120", "expected a number"),
        ("light_intensity", "bright", "not a level"),
        ("cmos_dynamic_range", True, "expected a number"),
    ],
)
def test_out_of_profile_values_are_refused_never_snapped(
    field: str, value: object, fragment: str
) -> None:
    with pytest.raises(InvalidConfigurationError) as caught:
        load_profile().encode({**VALID, field: value})
    assert caught.value.field == field
    assert fragment in str(caught.value)


def test_missing_and_unknown_parameters_are_named() -> None:
    profile = load_profile()
    partial = dict(VALID)
    del partial["light_intensity"]
    with pytest.raises(InvalidConfigurationError, match="light_intensity: missing"):
        profile.encode(partial)
    with pytest.raises(InvalidConfigurationError, match="gain"):
        profile.encode({**VALID, "gain": 3})


def _profile_text(**changes: object) -> str:
    raw = json.loads(load_profile_path().read_text())
    raw.update(changes)
    return json.dumps(raw)


def load_profile_path() -> Path:
    import scanhd.profiles

    return Path(scanhd.profiles.__file__).parent / "keyence-ljx8200.json"


def test_exposure_limit_and_forbidden_combinations_of_a_plant_profile() -> None:
    text = _profile_text(
        exposure_limit={
            "exposure": "exposure_time",
            "frequency": "sampling_frequency",
            "duty_margin": 0.2,
        },
        forbidden=[{"light_intensity": "high", "exposure_time": 240}],
    )
    profile = parse_profile(text, "plant.json")
    # 0.2 * 1e6 / 1000 = 200 us < 240 us
    with pytest.raises(InvalidConfigurationError, match="does not fit in the sampling period"):
        profile.encode({**VALID, "light_intensity": "low"})
    with pytest.raises(InvalidConfigurationError, match="forbidden"):
        profile.encode({**VALID, "sampling_frequency": 100})
    profile.encode({**VALID, "sampling_frequency": 100, "light_intensity": "low"})


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"name": ""}, "name"),
        ({"parameters": []}, "parameters"),
        ({"parameters": [{"name": "x", "levels": [1]}]}, "parameters[0].levels"),
        ({"parameters": [{"name": "x", "levels": [1, "a"]}]}, "parameters[0].levels"),
        ({"parameters": [{"name": "x", "levels": [1, 2], "win1": "yes"}]}, "parameters[0].win1"),
        (
            {"parameters": [{"name": "x", "levels": [1, 2], "driven_by": "photo"}]},
            "parameters[0].driven_by",
        ),
        ({"forbidden": [{"exposure_time": 480}]}, "forbidden[0].exposure_time"),
        (
            {
                "exposure_limit": {
                    "exposure": "light_intensity",
                    "frequency": "sampling_frequency",
                    "duty_margin": 0.9,
                }
            },
            "exposure_limit.exposure",
        ),
    ],
)
def test_profile_errors_name_the_file_and_the_field(changes: dict[str, object], field: str) -> None:
    with pytest.raises(ProfileError) as caught:
        parse_profile(_profile_text(**changes), "plant.json")
    assert caught.value.source == "plant.json"
    assert caught.value.field == field
    assert str(caught.value).startswith("plant.json: field")


def test_profile_file_on_disk_and_bad_json(tmp_path: Path) -> None:
    good = tmp_path / "mine.json"
    good.write_text(_profile_text(name="mine"))
    assert load_profile(good).name == "mine"
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ProfileError, match=r"bad\.json.*not valid JSON"):
        load_profile(bad)
    with pytest.raises(ProfileError, match="no bundled profile"):
        load_profile("no-such-sensor")
