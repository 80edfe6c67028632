"""The consistency checker ``C(t, o, s, theta)`` of the data flywheel, one named check each.

``instruction`` (the slots the instruction expresses are ``s``), ``appearance`` (the target
is on the object the photo shows), ``cross_view`` (the views of a key share theta; a split
of the model's predictions across them is a note), ``physical`` (theta is valid under the
sensor profile), ``label_error`` (out-of-sample memories do not confidently disagree with
theta, unless the canonical rules give theta for the object named or seen with confidence) and
``knowledge`` (theta follows the canonical rules of the default world).
"""

from flywheel.checks.checker import CheckerConfig, ConsistencyChecker
from flywheel.checks.faults import FaultKind, Injection, inject_faults
from flywheel.checks.parser import ParsedInstruction, Unreadable, parse_instruction
from flywheel.checks.results import (
    CheckResult,
    Criterion,
    CriterionSummary,
    SampleReport,
    format_summary,
    summarise,
)
from flywheel.checks.run import DatasetCheck, check_dataset, write_report
from flywheel.checks.triplets import Embeddings, Triplet, embed_triplets, read_triplets

__all__ = [
    "CheckResult",
    "CheckerConfig",
    "ConsistencyChecker",
    "Criterion",
    "CriterionSummary",
    "DatasetCheck",
    "Embeddings",
    "FaultKind",
    "Injection",
    "ParsedInstruction",
    "SampleReport",
    "Triplet",
    "Unreadable",
    "check_dataset",
    "embed_triplets",
    "format_summary",
    "inject_faults",
    "parse_instruction",
    "read_triplets",
    "summarise",
    "write_report",
]
