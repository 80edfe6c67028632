"""The paper's evaluation protocol, run for every method on the same embeddings and splits.

Splits (all keep the views of a key on one side):

- ``row``: a random share of the keys is the test side;
- ``position``, ``rotation``, ``lighting``: unseen keys under an unseen level of that factor,
  the held-out level rotating with the seed (:func:`scanhd.splits.factor_split`).

Over every seed it measures each method's metrics, training time and inference time per query;
on the row split also the data-efficiency curve (a share of the training keys) and ScanHD's
per-object accuracy; and it compares the binding forms, and each other measured default against
its runner-up (:data:`CHOICES`), on a validation split carved out of the training keys, so that
choosing among them never looks at a test side. On the same validation keys each baseline's
hyperparameters are chosen first, per seed, among the values of
:data:`~scanhd.baselines.SEARCH` (best average Exact, then all-five Exact), and that choice is
what the baseline is fitted with on every split of the seed.

Fits are independent, so ``jobs`` worker processes run them side by side; every fit is seeded
and runs on one BLAS and one torch thread (in a worker or in this process), so the report does
not depend on ``jobs``.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from scanhd.arrays import IntArray
from scanhd.baselines import BASELINES, Features, candidates
from scanhd.dataset import MANIFEST, Dataset
from scanhd.errors import DatasetError
from scanhd.evaluation.methods import METHODS, build_method
from scanhd.hd.encoding import BINDINGS
from scanhd.metrics import parameter_metrics
from scanhd.profile import SensorProfile
from scanhd.splits import factor_split, key_split, subsample_keys
from scanhd.training import TrainingConfig

SPLITS = ("row", "position", "rotation", "lighting")
CURVE_METHODS = ("scanhd", "early_fusion", "late_fusion", "text_lr", "obs_only", "rule_lookup")
CHOICES: dict[str, dict[str, float | str]] = {
    "projection encoding": {"encoding": "projection"},
    "margin 0.1": {"margin": 0.1},
    "independent decoding": {"unknown_penalty": 0.0},
}
"""Alternatives to defaults of :class:`~scanhd.training.TrainingConfig`, each changing one of
them (and the readouts where it leaves them nothing to read); the report sets them beside the
default on the same validation keys."""


@dataclass(frozen=True)
class EvaluationConfig:
    """What one evaluation run measures."""

    seeds: int = 3
    test_share: float = 0.2
    validation_share: float = 0.2
    training: TrainingConfig = field(default_factory=TrainingConfig)
    methods: tuple[str, ...] = METHODS
    fractions: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
    curve_methods: tuple[str, ...] = CURVE_METHODS


@dataclass(frozen=True)
class Fit:
    """One fit to run: a method, its training configuration and hyperparameters, two sides."""

    method: str
    training: TrainingConfig
    seed: int
    train: IntArray
    test: IntArray
    hyperparameters: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Run:
    """One method fitted on one split side and scored on the other."""

    metrics: dict[str, dict[str, Any]]
    train_s: float
    infer_ms: float
    predictions: IntArray


def split_rows(
    dataset: Dataset, split: str, seed: int, test_share: float
) -> tuple[IntArray, IntArray]:
    """``(train_rows, test_rows)`` of one split and seed; refuses a split with an empty side."""
    dataset.require_two_keys("every split")
    keys = dataset.column("key")
    source = str(dataset.root / MANIFEST)
    if split == "row":
        return key_split(keys, test_share, seed)
    factor = dataset.column(split)
    levels = sorted(set(factor))
    if len(levels) < 2:
        raise DatasetError(
            source,
            f"the {split} split needs two or more {split} values; every sample has "
            f"{split} '{levels[0]}', so the training side would be empty",
        )
    held_out = levels[seed % len(levels)]
    train, test = factor_split(keys, factor, held_out, test_share, seed)
    for side, rows in (("training", train), ("test", test)):
        if len(rows) == 0:
            raise DatasetError(
                source, f"the {split} split holding out '{held_out}' leaves the {side} side empty"
            )
    return train, test


def evaluate(
    dataset: Dataset,
    features: Features,
    profile: SensorProfile,
    config: EvaluationConfig,
    *,
    progress: bool = True,
    jobs: int = 1,
) -> dict[str, Any]:
    """Run the whole protocol and return the raw report (see :mod:`scanhd.evaluation.report`)."""
    keys = dataset.column("key")
    sides = {
        (split, seed): split_rows(dataset, split, seed, config.test_share)
        for split in SPLITS
        for seed in range(config.seeds)
    }
    validation = {
        seed: _validation_sides(keys, sides[("row", seed)][0], config.validation_share, seed)
        for seed in range(config.seeds)
    }
    with _Runner(dataset, features, profile, jobs, progress) as runner:
        search = _search(config, validation, runner)
        chosen = {key: _best(tried) for key, tried in search.items()}
        plan = list(_plan(config))
        fits: list[Fit | None] = []
        for kind, split, seed, method, detail in plan:
            train, test = sides[(split, seed)]
            training = config.training
            if kind == "curve":
                train = subsample_keys(keys, train, float(detail), seed)
            elif kind in ("binding", "choice"):
                train, test = validation[seed]
                if kind == "binding":
                    # The binding forms combine the embeddings' projections.
                    training = replace(training, binding=detail, encoding="projection")  # type: ignore[arg-type]
                else:
                    training = replace(training, **CHOICES.get(detail, {}))  # type: ignore[arg-type]
            if kind == "curve" and float(detail) == 1.0:
                fits.append(None)  # the whole training side: the row split's own run
            else:
                hyperparameters = chosen.get((method, seed), {})
                fits.append(Fit(method, training, seed, train, test, hyperparameters))
        done = runner.run([fit for fit in fits if fit is not None], "evaluate")
    return _assemble(dataset, profile, config, plan, fits, done, sides, search)


def _validation_sides(
    keys: Sequence[str], train: IntArray, share: float, seed: int
) -> tuple[IntArray, IntArray]:
    """The validation split carved out of a training side: ``(inner_train, validation)``."""
    inner_train, inner_validation = key_split([keys[i] for i in train], share, seed)
    return train[inner_train], train[inner_validation]


Search = dict[tuple[str, int], list[tuple[dict[str, Any], tuple[float, float]]]]
"""Per (baseline, seed), each candidate with its validation (average, all-five) Exact."""


def _search(
    config: EvaluationConfig, validation: dict[int, tuple[IntArray, IntArray]], runner: _Runner
) -> Search:
    """Score every candidate of every searched baseline on each seed's validation keys."""
    entries = [
        (name, seed, candidate)
        for seed in range(config.seeds)
        for name in config.methods
        if name in BASELINES and len(candidates(name)) > 1
        for candidate in candidates(name)
    ]
    fits = [
        Fit(name, config.training, seed, *validation[seed], candidate)
        for name, seed, candidate in entries
    ]
    search: Search = defaultdict(list)
    for (name, seed, candidate), run in zip(entries, runner.run(fits, "search"), strict=True):
        score = (run.metrics["average"]["exact"], run.metrics["all_five"]["exact"])
        search[(name, seed)].append((candidate, score))
    return dict(search)


def _best(tried: list[tuple[dict[str, Any], tuple[float, float]]]) -> dict[str, Any]:
    """The candidate with the best validation (average, all-five) Exact; the first on a tie."""
    return max(tried, key=lambda entry: entry[1])[0]


def _assemble(
    dataset: Dataset,
    profile: SensorProfile,
    config: EvaluationConfig,
    plan: Sequence[tuple[str, str, int, str, str]],
    fits: Sequence[Fit | None],
    done: Sequence[Run],
    sides: dict[tuple[str, int], tuple[IntArray, IntArray]],
    search: Search,
) -> dict[str, Any]:
    """The raw report from the runs, in plan order."""
    splits: dict[str, dict[str, list[Run]]] = defaultdict(lambda: defaultdict(list))
    curve: dict[str, dict[str, list[Run]]] = defaultdict(lambda: defaultdict(list))
    bindings: dict[str, list[Run]] = defaultdict(list)
    choices: dict[str, list[Run]] = defaultdict(list)
    objects = dataset.column("object")
    per_object: dict[str, list[IntArray]] = defaultdict(list)
    breakdown: dict[str, dict[str, list[dict[str, Any]]]] = defaultdict(lambda: defaultdict(list))
    results = iter(done)
    for (kind, split, seed, method, detail), fit in zip(plan, fits, strict=True):
        run = splits["row"][method][-1] if fit is None else next(results)
        if kind == "split":
            train, test = sides[(split, seed)]
            splits[split][method].append(run)
            if split == "row":
                for group, metrics in _breakdown(dataset, profile, train, test, run).items():
                    breakdown[method][group].append(metrics)
            if split == "row" and method == "scanhd":
                for row, prediction in zip(test, run.predictions, strict=True):
                    per_object[objects[row]].append(prediction == dataset.targets[row])
        elif kind == "curve":
            curve[method][detail].append(run)
        elif kind == "binding":
            bindings[detail].append(run)
        else:
            choices[detail].append(run)
    return {
        "splits": splits,
        "curve": curve,
        "bindings": bindings,
        "choices": {"default": choices.pop("default"), **choices},
        "breakdown": breakdown,
        "search": _search_summary(search, config.seeds),
        "per_object": {
            name: 100.0 * np.mean(np.stack(rows), axis=0) for name, rows in per_object.items()
        },
        "sides": {
            split: [len(sides[(split, s)][0]) for s in range(config.seeds)] for split in SPLITS
        },
    }


def _search_summary(search: Search, seeds: int) -> dict[str, Any]:
    """Per baseline: each candidate's validation scores over seeds and the choice per seed."""
    summary: dict[str, Any] = {}
    for name in sorted({name for name, _ in search}):
        per_seed = [search[(name, seed)] for seed in range(seeds)]
        summary[name] = {
            "candidates": [
                {
                    "hyperparameters": candidate,
                    "average": _mean_std([tried[i][1][0] for tried in per_seed]),
                    "all_five": _mean_std([tried[i][1][1] for tried in per_seed]),
                }
                for i, (candidate, _) in enumerate(per_seed[0])
            ],
            "chosen": [_best(tried) for tried in per_seed],
        }
    return summary


class _Runner:
    """Runs fits in this process (``jobs`` 1) or in a pool of ``jobs`` worker processes."""

    def __init__(
        self,
        dataset: Dataset,
        features: Features,
        profile: SensorProfile,
        jobs: int,
        progress: bool,
    ) -> None:
        self.context = (dataset, features, profile)
        self.jobs = max(1, jobs)
        self.progress = progress
        self.pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> _Runner:
        if self.jobs > 1:
            self.pool = ProcessPoolExecutor(
                self.jobs, get_context("spawn"), _start_worker, self.context
            )
        return self

    def __exit__(self, *exc: object) -> None:
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)

    def run(self, fits: Sequence[Fit], desc: str) -> list[Run]:
        """Every fit's run, in the order given."""
        bar = tqdm(total=len(fits), desc=desc, unit="fit", disable=not self.progress)
        runs: list[Run] = []
        if self.pool is None:
            import torch

            _start_worker(*self.context, limit_threads=False)
            threads = torch.get_num_threads()
            # One thread as in a pool's workers, so that results do not depend on ``jobs``.
            torch.set_num_threads(1)
            try:
                with threadpool_limits(1):
                    for fit in fits:
                        bar.set_postfix_str(f"seed {fit.seed} {fit.method}")
                        runs.append(_work(fit))
                        bar.update()
            finally:
                torch.set_num_threads(threads)
        else:
            for run in self.pool.map(_work, fits):
                runs.append(run)
                bar.update()
        bar.close()
        return runs


_WORKER: dict[str, Any] = {}


def _start_worker(
    dataset: Dataset, features: Features, profile: SensorProfile, limit_threads: bool = True
) -> None:
    """Hold a worker's data; a pool's workers each keep to one thread of BLAS and of torch."""
    _WORKER.update(dataset=dataset, features=features, profile=profile)
    if limit_threads:
        import torch

        torch.set_num_threads(1)
        _WORKER["limits"] = threadpool_limits(1)


def _work(fit: Fit) -> Run:
    return _run(
        fit.method,
        _WORKER["profile"],
        fit.training,
        fit.seed,
        _WORKER["dataset"],
        _WORKER["features"],
        fit.train,
        fit.test,
        fit.hyperparameters,
    )


BREAKDOWN_GROUPS = ("lighting full", "lighting side", "lighting dark", "unseen target name")


def _breakdown(
    dataset: Dataset, profile: SensorProfile, train: IntArray, test: IntArray, run: Run
) -> dict[str, dict[str, Any]]:
    """A run's metrics on the test views of each lighting, and on the test keys whose target
    name no training key uses."""
    lighting = np.array(dataset.column("lighting"))[test]
    names = [sample.slots["target"] for sample in dataset.samples]
    trained = {names[i] for i in train}
    masks = {f"lighting {level}": lighting == level for level in ("full", "side", "dark")}
    masks["unseen target name"] = np.array([names[i] not in trained for i in test])
    truth = dataset.targets[test]
    return {
        group: parameter_metrics(profile, truth[mask], run.predictions[mask])
        for group, mask in masks.items()
        if mask.any()
    }


def _plan(config: EvaluationConfig) -> Iterator[tuple[str, str, int, str, str]]:
    """Every fit of a run as ``(kind, split, seed, method, detail)``."""
    for seed in range(config.seeds):
        for split in SPLITS:
            for method in config.methods:
                yield "split", split, seed, method, ""
        for fraction in config.fractions:
            for method in config.curve_methods:
                if method in config.methods:
                    yield "curve", "row", seed, method, f"{fraction:g}"
        for binding in BINDINGS:
            yield "binding", "row", seed, "scanhd", binding
        for choice in ("default", *CHOICES):
            yield "choice", "row", seed, "scanhd", choice


def _run(
    method_name: str,
    profile: SensorProfile,
    training: TrainingConfig,
    seed: int,
    dataset: Dataset,
    features: Features,
    train: IntArray,
    test: IntArray,
    hyperparameters: dict[str, Any] | None = None,
) -> Run:
    method = build_method(method_name, profile, training, seed, hyperparameters or {})
    train_features, test_features = features.select(train), features.select(test)
    start = time.perf_counter()
    method.fit(train_features, dataset.targets[train])
    train_s = time.perf_counter() - start
    start = time.perf_counter()
    predictions = method.predict(test_features)
    infer_ms = 1e3 * (time.perf_counter() - start) / len(test)
    metrics = parameter_metrics(profile, dataset.targets[test], predictions)
    return Run(metrics, train_s, infer_ms, predictions)


def summarise(runs: Sequence[Run]) -> dict[str, Any]:
    """Mean and std over seeds of every metric, and of the two timings."""
    first = runs[0].metrics
    summary: dict[str, Any] = {}
    for name, values in first.items():
        summary[name] = {
            metric: None
            if values[metric] is None
            else _mean_std([run.metrics[name][metric] for run in runs])
            for metric in ("exact", "win1", "f1")
            if not (name == "all_five" and metric == "f1")
        }
    summary["train_s"] = _mean_std([run.train_s for run in runs])
    summary["infer_ms"] = _mean_std([run.infer_ms for run in runs])
    return summary


def _mean_std(values: Sequence[float]) -> list[float]:
    return [round(float(np.mean(values)), 4), round(float(np.std(values)), 4)]
