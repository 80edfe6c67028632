"""The stats page's charts and tables, from the flywheel's figures."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime

from markupsafe import Markup

from app.web.charts import Series, bar_chart, line_chart
from flywheel.store.stats import FlywheelStats
from flywheel.store.vocabulary import Decision

NONE = "n/a"
"""A table cell without a figure."""
STEP_FORMATS = {"hour": "%m-%d %H:00", "day": "%Y-%m-%d", "week": "%Y-%m-%d"}


@dataclass(frozen=True)
class Figure:
    """A chart and the table of its numbers; ``chart`` is ``None`` when there is no data yet."""

    chart: Markup | None
    columns: list[str]
    rows: list[list[str]]


def stats_figures(stats: FlywheelStats, parameters: Sequence[str]) -> dict[str, Figure]:
    return {
        "queue": _queue(stats),
        "verdicts": _verdicts(stats),
        "alarms": _alarms(stats),
        "models": _models(stats, parameters),
        "retrains": _retrains(stats),
    }


def _steps(stats: FlywheelStats) -> list[str]:
    return [point.start.strftime(STEP_FORMATS[stats.step]) for point in stats.queue]


def _queue(stats: FlywheelStats) -> Figure:
    columns = [f"{stats.step.title()} (UTC)", "Waiting"]
    if not stats.queue:
        return Figure(None, columns, [])
    steps = _steps(stats)
    waiting = [point.waiting for point in stats.queue]
    chart = line_chart(
        "chart-queue",
        f"Items waiting for a reviewer, by {stats.step}",
        steps,
        [Series("waiting", waiting)],
        y_label="items waiting",
    )
    rows = [[step, str(count)] for step, count in zip(steps, waiting, strict=True)]
    return Figure(chart, columns, rows)


def _verdicts(stats: FlywheelStats) -> Figure:
    seen = {decision for point in stats.queue for decision in point.verdicts}
    decisions = [*Decision, *sorted(seen - set(Decision))]
    columns = [f"{stats.step.title()} (UTC)", *(d.title() for d in decisions)]
    if not seen:
        return Figure(None, columns, [])
    steps = _steps(stats)
    counts = [[point.verdicts.get(decision, 0) for decision in decisions] for point in stats.queue]
    chart = bar_chart(
        "chart-verdicts",
        f"Verdicts given, by {stats.step} and decision",
        steps,
        [Series(d, [row[i] for row in counts]) for i, d in enumerate(decisions)],
        y_label="verdicts",
        stacked=True,
    )
    rows = [[step, *map(str, row)] for step, row in zip(steps, counts, strict=True)]
    return Figure(chart, columns, rows)


def _alarms(stats: FlywheelStats) -> Figure:
    columns = ["Criterion", "Raised", "Decided", "Confirmed", "Reviewers agreed"]
    if not stats.alarms:
        return Figure(None, columns, [])
    names = [alarm.criterion for alarm in stats.alarms]
    chart = bar_chart(
        "chart-alarms",
        "Alarms by criterion: confirmed, dismissed or not yet decided by a reviewer",
        names,
        [
            Series("confirmed", [alarm.confirmed for alarm in stats.alarms]),
            Series("dismissed", [alarm.decided - alarm.confirmed for alarm in stats.alarms]),
            Series("undecided", [alarm.raised - alarm.decided for alarm in stats.alarms]),
        ],
        y_label="items",
        stacked=True,
    )
    rows = [
        [
            alarm.criterion,
            str(alarm.raised),
            str(alarm.decided),
            str(alarm.confirmed),
            NONE if alarm.agreement is None else f"{alarm.agreement:.1f}%",
        ]
        for alarm in stats.alarms
    ]
    return Figure(chart, columns, rows)


def _models(stats: FlywheelStats, parameters: Sequence[str]) -> Figure:
    names = [*parameters, "average"]
    columns = ["Version", "Held-out samples", *names]
    if not stats.models:
        return Figure(None, columns, [])
    versions = [model.version for model in stats.models]
    values = [
        [*(model.exact.get(name) for name in parameters), model.average] for model in stats.models
    ]
    chart = line_chart(
        "chart-models",
        "Held-out Exact per parameter, by model version",
        versions,
        [Series(name, [row[i] for row in values]) for i, name in enumerate(names)],
        y_label="Exact (%)",
        y_max=100.0,
    )
    rows = [
        [
            model.version + (" (active)" if model.active else ""),
            str(model.holdout_samples),
            *(NONE if value is None else f"{value:.1f}" for value in row),
        ]
        for model, row in zip(stats.models, values, strict=True)
    ]
    return Figure(chart, columns, rows)


def _retrains(stats: FlywheelStats) -> Figure:
    columns = ["Started (UTC)", "Candidate", "Kind", "Promoted"]
    columns += ["Corrections", "Learned", "Unlearned"]
    if not stats.retrains:
        return Figure(None, columns, [])
    labels = [retrain.version for retrain in stats.retrains]
    chart = bar_chart(
        "chart-retrains",
        "Reviewers' corrections learned, and samples unlearned, per retrain",
        labels,
        [
            Series("corrections learned", [retrain.corrections for retrain in stats.retrains]),
            Series("unlearned", [retrain.unlearned for retrain in stats.retrains]),
        ],
        y_label="samples",
    )
    rows = [
        [
            _minute(retrain.started_at),
            retrain.version,
            retrain.kind,
            "yes" if retrain.promoted else "no",
            str(retrain.corrections),
            str(retrain.learned),
            str(retrain.unlearned),
        ]
        for retrain in stats.retrains
    ]
    return Figure(chart, columns, rows)


def _minute(moment: datetime) -> str:
    return moment.strftime("%Y-%m-%d %H:%M")
