"""Check (iv), physical validity: every value a level of the profile, and the profile's rules.

Every offending parameter is named, not only the first; nothing is snapped to a level.
"""

from __future__ import annotations

from collections.abc import Mapping

from flywheel.checks.results import CheckResult, Criterion
from scanhd.errors import InvalidConfigurationError
from scanhd.profile import SensorProfile

NAME = Criterion.PHYSICAL


def check_physical(profile: SensorProfile, parameters: Mapping[str, object]) -> CheckResult:
    """Validity of ``parameters`` under ``profile`` (levels, exposure limit, forbidden sets)."""
    problems: dict[str, str] = {}
    for name in sorted(set(parameters) - set(profile.names)):
        problems[name] = f"{name}: not a parameter of the profile {profile.name}"
    causes: list[str] = ["unknown parameter"] if problems else []
    for spec in profile.parameters:
        if spec.name not in parameters:
            problems[spec.name] = f"{spec.name}: missing"
            causes.append("missing parameter")
            continue
        try:
            spec.index_of(parameters[spec.name])
        except InvalidConfigurationError as exc:
            problems[spec.name] = str(exc)
            causes.append("value not a level of the profile")
    if not problems:
        try:
            profile.encode(parameters)
        except InvalidConfigurationError as exc:
            return CheckResult.fail(
                NAME, "combination not allowed by the profile", str(exc), score=1.0
            )
        return CheckResult.ok(NAME, f"a valid configuration of {profile.name}")
    return CheckResult.fail(
        NAME, causes[0], "; ".join(problems.values()), score=float(len(problems))
    )
