import numpy as np
import pytest

from scanhd.metrics import parameter_metrics
from scanhd.profile import SensorProfile


def test_exact_win1_f1_and_all_five(profile: SensorProfile) -> None:
    truth = np.array([[0, 0, 0, 0, 0], [1, 1, 1, 1, 1], [2, 2, 2, 2, 2], [0, 1, 2, 0, 1]])
    predicted = np.array([[0, 0, 0, 0, 0], [2, 1, 1, 1, 1], [0, 1, 2, 2, 2], [0, 1, 2, 0, 1]])
    result = parameter_metrics(profile, truth, predicted)
    frequency = result["sampling_frequency"]
    assert frequency["exact"] == pytest.approx(50.0)
    assert frequency["win1"] == pytest.approx(75.0)  # 0 vs 2 is two levels off
    assert result["measurement_range_x"]["win1"] is None
    assert result["measurement_range_x"]["exact"] == pytest.approx(75.0)
    assert result["exposure_time"]["f1"] == pytest.approx(100.0)
    assert result["all_five"]["exact"] == pytest.approx(50.0)
    # Row 1: frequency one level off (tolerated), rest exact. Row 2: range off -> not tolerated.
    assert result["all_five"]["win1"] == pytest.approx(75.0)
    names = profile.names
    assert result["average"]["exact"] == pytest.approx(np.mean([result[n]["exact"] for n in names]))
    assert result["average"]["win1"] == pytest.approx(
        np.mean([result[n]["win1"] for n in names if n != "measurement_range_x"])
    )


def test_macro_f1_weighs_rare_classes(profile: SensorProfile) -> None:
    truth = np.zeros((10, 5), dtype=np.int64)
    truth[0] = 2
    predicted = np.zeros((10, 5), dtype=np.int64)
    result = parameter_metrics(profile, truth, predicted)
    assert result["light_intensity"]["exact"] == pytest.approx(90.0)
    # Class 0: P=0.9, R=1 -> F1 0.947; class 2: F1 0; class 1 absent -> 0. Macro over 3 labels.
    assert result["light_intensity"]["f1"] == pytest.approx(100 * (2 * 0.9 / 1.9) / 3, abs=0.01)


def test_shape_mismatch_is_an_error(profile: SensorProfile) -> None:
    with pytest.raises(ValueError, match="differ in shape"):
        parameter_metrics(profile, np.zeros((3, 5), np.int64), np.zeros((2, 5), np.int64))
