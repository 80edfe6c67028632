"""The evaluation protocol of the paper: splits, methods side by side, reports."""

from scanhd.evaluation.protocol import SPLITS, EvaluationConfig, evaluate
from scanhd.evaluation.report import build_report, write_report

__all__ = ["SPLITS", "EvaluationConfig", "build_report", "evaluate", "write_report"]
