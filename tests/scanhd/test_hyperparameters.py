from dataclasses import fields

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
