from dataclasses import fields

import pytest

from scanhd.hyperparameters import Hyperparameters
from scanhd.profile import SensorProfile
from scanhd.training import TrainingConfig


def test_a_training_configuration_gives_the_recommender_its_hyperparameters_alone(
    profile: SensorProfile,
) -> None:
    config = TrainingConfig(dim=512, epochs=2, validation_share=0.3, review_precision=0.9)
    recommender = config.recommender(profile)
    assert type(recommender.hyperparameters) is Hyperparameters
    assert recommender.hyperparameters == Hyperparameters(dim=512, epochs=2)
    assert list(config.to_json()) == [item.name for item in fields(Hyperparameters)]


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"encoding": "pixels"}, "encoding must be one of ('slots', 'projection'), not 'pixels'"),
        ({"readouts": "some"}, "readouts must be one of ('by_driver', 'whole'), not 'some'"),
        ({"dim": 0}, "dim must be at least 1, not 0"),
        ({"unknown_penalty": -1.0}, "unknown_penalty must be 0 or more, not -1.0"),
        ({"relit_views": -1}, "relit_views must be at least 0, not -1"),
        ({"relighting_strength": -0.5}, "relighting_strength must be 0 or more, not -0.5"),
        ({"review_precision": 0.0}, "review_precision must lie in (0, 1], not 0.0"),
    ],
)
def test_a_setting_out_of_range_is_refused_when_the_configuration_is_made(
    changes: dict[str, object], message: str
) -> None:
    with pytest.raises(ValueError) as refused:
        TrainingConfig(**changes)  # type: ignore[arg-type]
    assert str(refused.value) == message
