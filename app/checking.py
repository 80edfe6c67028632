"""The consistency checks a worker runs on stored samples (feedback, revisions)."""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

from flywheel.review.verdicts import CheckSample
from flywheel.store.models import Sample
from scanhd.errors import InvalidConfigurationError
from scanhd.profile import SensorProfile


def build_sample_checker(profile: SensorProfile) -> CheckSample:
    """Checks of one stored sample, as JSON results ``{name, passed, reason, score}``."""

    def check(session: Session, sample: Sample) -> list[dict[str, Any]]:
        try:
            profile.encode(sample.parameters)
            physical = {"name": "physical", "passed": True, "reason": "within the profile"}
        except InvalidConfigurationError as exc:
            physical = {"name": "physical", "passed": False, "reason": str(exc), "score": 1.0}
        return [physical]

    return check
