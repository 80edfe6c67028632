"""Turning a protocol run into ``report.json``, Markdown tables and PNG plots.

``report.json`` holds, in percent, ``splits.<split>.<method>.<name>.{exact, win1, f1}`` as
``[mean, std]`` over seeds (``win1`` null for the measurement range), with ``train_s`` and
``infer_ms`` (per query) beside each method's metrics. The Markdown follows the paper's tables:
Table 1 the row-random split per parameter, Table 2 the cross-splits, Table 3 the modality
ablation.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only; no display on a plant server
import matplotlib.pyplot as plt
import numpy as np

from scanhd.evaluation.protocol import BREAKDOWN_GROUPS, SPLITS, summarise
from scanhd.profile import SensorProfile

ABLATION = ("scanhd", "scanhd_text_only", "scanhd_obs_only")


def build_report(
    raw: dict[str, Any], profile: SensorProfile, context: dict[str, Any]
) -> dict[str, Any]:
    """The JSON-ready report of a protocol run; ``context`` describes data and configuration."""
    return {
        **context,
        "splits": {
            split: {method: summarise(runs) for method, runs in raw["splits"][split].items()}
            for split in SPLITS
        },
        "data_efficiency": {
            method: {fraction: summarise(runs) for fraction, runs in by_fraction.items()}
            for method, by_fraction in raw["curve"].items()
        },
        "bindings": {binding: summarise(runs) for binding, runs in raw["bindings"].items()},
        "choices": {choice: summarise(runs) for choice, runs in raw["choices"].items()},
        "breakdown": {
            method: {group: _summarise_metrics(runs) for group, runs in groups.items()}
            for method, groups in raw.get("breakdown", {}).items()
        },
        "per_object": {
            name: dict(zip(profile.names, map(float, values), strict=True))
            for name, values in sorted(raw["per_object"].items())
        },
        "baseline_search": raw.get("search", {}),
        "training_samples": raw["sides"],
    }


def _summarise_metrics(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Mean and std over seeds of every parameter's Exact, the average and all-five Exact."""
    return {
        name: [round(float(np.mean(v)), 4), round(float(np.std(v)), 4)]
        for name in runs[0]
        for v in [[run[name]["exact"] for run in runs]]
    }


def write_report(out_dir: Path, report: dict[str, Any], profile: SensorProfile) -> Path:
    """Write ``report.json``, ``report.md`` and the plots atomically into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    try:
        (staging / "report.json").write_text(json.dumps(report, indent=2) + "\n")
        plots = [_plot_curve(staging, report), _plot_objects(staging, report, profile)]
        (staging / "report.md").write_text(markdown(report, profile, plots))
        if out_dir.exists():
            shutil.rmtree(out_dir)
        os.replace(staging, out_dir)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return out_dir


def markdown(report: dict[str, Any], profile: SensorProfile, plots: Sequence[str] = ()) -> str:
    """The tables of the report as Markdown."""
    row = report["splits"]["row"]
    lines = [
        "# ScanHD evaluation",
        "",
        _context_line(report),
        "",
        "Percentages, mean +- std over seeds. Win@1 is not reported for the measurement range.",
        "",
        "## Table 1. Row-random split",
        "",
        *_parameter_table(row, profile, list(row)),
        "",
        "## Table 2. Cross-split generalisation (average Exact / all-five Exact)",
        "",
        *_cross_table(report["splits"], list(row)),
        "",
        "## Table 3. Modality ablation (row-random split, Exact)",
        "",
        *_ablation_table(row, profile),
        "",
        "## Table 4. Row-random split by lighting and on unseen target names (average Exact / "
        "all-five Exact)",
        "",
        "`unseen target name`: the test keys whose target region no training key names. "
        "Reference rows: `scanhd_oracle_features` feeds ScanHD's memories, readouts and "
        "decoding the true slots, surface and size (one-hot) instead of embeddings, a check of "
        "what the memories can hold; `ceiling_true_fields` is the learnable ceiling, the most "
        "specific consistent lookup of the training keys' levels over the same true fields "
        "(a value no training key has is no evidence).",
        "",
        *_breakdown_table(report.get("breakdown", {})),
        "",
        "## Binding forms of the projection encoding (validation keys carved from the training "
        "side)",
        "",
        *_binding_table(report["bindings"], report.get("default_binding")),
        "",
        "## Baseline hyperparameters (the same validation keys)",
        "",
        "Each baseline is fitted, per seed, with the values below that scored best on the "
        "validation keys (average Exact, then all-five Exact); the scores are over seeds.",
        "",
        *_search_table(report.get("baseline_search", {})),
        "",
        "## Training choices (the same validation keys)",
        "",
        "Each row changes one default of the training configuration on the validation keys. "
        "The default reads the intent slots (coverage, detail, target region), the object and "
        "the target's surface and size from the embeddings and encodes them as role-filler "
        "hypervectors with pair bindings (the slots encoding); `projection encoding` is the "
        "earlier default, a random-projection sign encoding of the embeddings themselves with "
        "readouts by driver. The refinement margin is 0.15; the configuration is decoded "
        "jointly, one that training has not shown paying 0.03.",
        "",
        *_choice_table(report["choices"]),
        "",
        "## Data efficiency (row-random split, average Exact)",
        "",
        *_curve_table(report["data_efficiency"]),
        "",
        "## Cost per method (row-random split)",
        "",
        "| method | training (s) | inference (ms per query) |",
        "|---|---|---|",
        *[
            f"| {method} | {_pm(row[method]['train_s'], 2)} | {_pm(row[method]['infer_ms'], 4)} |"
            for method in row
        ],
        "",
    ]
    for plot in plots:
        lines += [f"![{plot}]({plot})", ""]
    return "\n".join(lines)


def _context_line(report: dict[str, Any]) -> str:
    data = report.get("data", {})
    return (
        f"Data: `{data.get('directory', '?')}` ({data.get('samples', '?')} samples, "
        f"{data.get('keys', '?')} keys); encoder {report.get('encoder', '?')}; "
        f"{report.get('seeds', '?')} seeds; D = {report.get('dim', '?')}."
    )


def _pm(pair: Sequence[float] | None, digits: int = 1) -> str:
    if pair is None:
        return "-"
    return f"{pair[0]:.{digits}f} +- {pair[1]:.{digits}f}"


def _parameter_table(
    results: dict[str, Any], profile: SensorProfile, methods: list[str]
) -> list[str]:
    names = [*profile.names, "average"]
    header = (
        "| method | " + " | ".join(f"{n} Exact | Win@1 | F1" for n in names) + " | all-five Exact |"
    )
    rule = "|---|" + "---|---|---|" * len(names) + "---|"
    lines = [header, rule]
    for method in methods:
        cells = []
        for name in names:
            entry = results[method][name]
            cells += [_pm(entry["exact"]), _pm(entry["win1"]), _pm(entry["f1"])]
        cells.append(_pm(results[method]["all_five"]["exact"]))
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return lines


def _cross_table(splits: dict[str, Any], methods: list[str]) -> list[str]:
    lines = ["| method | " + " | ".join(SPLITS) + " |", "|---|" + "---|" * len(SPLITS)]
    for method in methods:
        cells = [
            f"{_pm(splits[s][method]['average']['exact'])} / "
            f"{_pm(splits[s][method]['all_five']['exact'])}"
            for s in SPLITS
        ]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return lines


def _ablation_table(row: dict[str, Any], profile: SensorProfile) -> list[str]:
    names = [*profile.names, "average", "all_five"]
    lines = ["| method | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for method in ABLATION:
        if method in row:
            cells = [_pm(row[method][name]["exact"]) for name in names]
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return lines


def _breakdown_table(breakdown: dict[str, Any]) -> list[str]:
    if not breakdown:
        return ["(not measured)"]
    groups = list(BREAKDOWN_GROUPS)
    lines = ["| method | " + " | ".join(groups) + " |", "|---|" + "---|" * len(groups)]
    for method, by_group in breakdown.items():
        cells = [
            f"{_pm(by_group[g]['average'])} / {_pm(by_group[g]['all_five'])}"
            if g in by_group
            else "-"
            for g in groups
        ]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return lines


def _binding_table(bindings: dict[str, Any], default: str | None) -> list[str]:
    lines = ["| binding | average Exact | all-five Exact |", "|---|---|---|"]
    for binding, summary in bindings.items():
        mark = " (default)" if binding == default else ""
        lines.append(
            f"| {binding}{mark} | {_pm(summary['average']['exact'])} | "
            f"{_pm(summary['all_five']['exact'])} |"
        )
    return lines


def _choice_table(choices: dict[str, Any]) -> list[str]:
    lines = ["| configuration | average Exact | all-five Exact |", "|---|---|---|"]
    for choice, summary in choices.items():
        lines.append(
            f"| {choice} | {_pm(summary['average']['exact'])} | "
            f"{_pm(summary['all_five']['exact'])} |"
        )
    return lines


def _search_table(search: dict[str, Any]) -> list[str]:
    if not search:
        return ["(no baseline searched)"]
    lines = [
        "| baseline | values | average Exact | all-five Exact | chosen on seeds |",
        "|---|---|---|---|---|",
    ]
    for name, entry in search.items():
        for candidate in entry["candidates"]:
            values = ", ".join(f"{k}={v}" for k, v in candidate["hyperparameters"].items())
            seeds = [
                str(i) for i, c in enumerate(entry["chosen"]) if c == candidate["hyperparameters"]
            ]
            lines.append(
                f"| {name} | {values} | {_pm(candidate['average'])} | "
                f"{_pm(candidate['all_five'])} | {', '.join(seeds) or '-'} |"
            )
    return lines


def _curve_table(curve: dict[str, Any]) -> list[str]:
    if not curve:
        return ["(not measured)"]
    fractions = list(next(iter(curve.values())))
    lines = [
        "| method | " + " | ".join(f"{float(f):.0%}" for f in fractions) + " |",
        "|---|" + "---|" * len(fractions),
    ]
    for method, by_fraction in curve.items():
        cells = [_pm(by_fraction[f]["average"]["exact"]) for f in fractions]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return lines


def _plot_curve(out_dir: Path, report: dict[str, Any]) -> str:
    name = "data_efficiency.png"
    figure, axis = plt.subplots(figsize=(7, 4.5))
    for method, by_fraction in report["data_efficiency"].items():
        fractions = [100 * float(f) for f in by_fraction]
        means = np.array([by_fraction[f]["average"]["exact"][0] for f in by_fraction])
        stds = np.array([by_fraction[f]["average"]["exact"][1] for f in by_fraction])
        axis.plot(fractions, means, marker="o", label=method)
        axis.fill_between(fractions, means - stds, means + stds, alpha=0.15)
    axis.set_xlabel("share of the training keys (%)")
    axis.set_ylabel("average Exact (%)")
    axis.set_title("Data efficiency, row-random split")
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(out_dir / name, dpi=120)
    plt.close(figure)
    return name


def _plot_objects(out_dir: Path, report: dict[str, Any], profile: SensorProfile) -> str:
    name = "per_object.png"
    objects = list(report["per_object"])
    values = np.array([[report["per_object"][o][p] for p in profile.names] for o in objects])
    figure, axis = plt.subplots(figsize=(8, 0.4 * len(objects) + 1.5))
    image = axis.imshow(values, vmin=0, vmax=100, cmap="viridis", aspect="auto")
    axis.set_xticks(range(len(profile.names)), profile.names, rotation=30, ha="right")
    axis.set_yticks(range(len(objects)), objects)
    for (i, j), value in np.ndenumerate(values):
        axis.text(
            j,
            i,
            f"{value:.0f}",
            ha="center",
            va="center",
            fontsize=7,
            color="white" if value < 60 else "black",
        )
    figure.colorbar(image, label="Exact (%)")
    axis.set_title("ScanHD per object, row-random split")
    figure.tight_layout()
    figure.savefig(out_dir / name, dpi=120)
    plt.close(figure)
    return name
