"""The OpenAPI document's parts that depend on the configured sensor profile.

The request and response models are built at import, for any profile; the parameters' schema
and the examples come from the configured profile when the document is first asked for.
"""

from __future__ import annotations

from typing import Any

from app.schemas import PARAMETERS_PLACEHOLDER
from scanhd.errors import InvalidConfigurationError
from scanhd.profile import Level, SensorProfile

PARAMETERS_SCHEMA = "ScannerParameters"
ANSWER_EXAMPLE = "Recommendation"
ANSWER_EXAMPLE_REFERENCE = {"$ref": f"#/components/examples/{ANSWER_EXAMPLE}"}
"""Where a route's documentation refers to an answer of ``/v1/recommend``."""

_PLACEHOLDER_KEY = next(iter(PARAMETERS_PLACEHOLDER))


def profile_document(document: dict[str, Any], profile: SensorProfile) -> dict[str, Any]:
    """``document`` (as FastAPI generated it) with the parameters and examples of ``profile``."""
    _refer_to_parameters(document)
    components = document.setdefault("components", {})
    components.setdefault("schemas", {})[PARAMETERS_SCHEMA] = parameters_schema(profile)
    components.setdefault("examples", {})[ANSWER_EXAMPLE] = {"value": answer_example(profile)}
    return document


def parameters_schema(profile: SensorProfile) -> dict[str, Any]:
    """Every parameter of ``profile``, and only its levels.

    The profile enforces this (and its rules, which JSON Schema cannot say) and answers with the
    offending field; the schema says it too so that clients and generated tests know the values.
    """
    schema: dict[str, Any] = {
        "type": "object",
        "properties": {
            spec.name: {"enum": list(spec.levels), "title": spec.label}
            for spec in profile.parameters
        },
        "required": list(profile.names),
        "additionalProperties": False,
    }
    example = example_parameters(profile)
    try:
        profile.encode(example)
    except InvalidConfigurationError:
        return schema  # the middle levels break a rule: no example rather than a wrong one
    return {**schema, "examples": [example]}


def example_parameters(profile: SensorProfile) -> dict[str, Level]:
    """The middle level of every parameter."""
    return {spec.name: spec.levels[len(spec.levels) // 2] for spec in profile.parameters}


def answer_example(profile: SensorProfile) -> dict[str, Any]:
    return {
        "recommendation_id": "5f0c3a8e2b9d4c1e8f7a6b5c4d3e2f1a",
        "model_version": "20261214-181502-3fa1c2d4",
        "parameters": {
            name: {"value": value, "scores": {str(value): 0.41}, "margin": 0.12}
            for name, value in example_parameters(profile).items()
        },
        "review_recommended": False,
        "latency_ms": 14.2,
    }


def _refer_to_parameters(node: Any) -> None:
    """Replace each placeholder of the parameters' schema by a reference to it."""
    if isinstance(node, dict):
        if node.pop(_PLACEHOLDER_KEY, None) is not None:
            node["$ref"] = f"#/components/schemas/{PARAMETERS_SCHEMA}"
        for value in node.values():
            _refer_to_parameters(value)
    elif isinstance(node, list):
        for value in node:
            _refer_to_parameters(value)
