"""The consistency checker ``C(t, o, s, theta)``: six named checks over triplets.

:meth:`ConsistencyChecker.fit` learns from a reference set (a whole dataset to check, or the
canonical samples a new triplet is checked against): out-of-fold ScanHD memories and object
recognition, k-fold by key. :meth:`ConsistencyChecker.check` judges triplets: a reference
sample (same id, same embeddings) is judged with its out-of-fold scores, any other triplet
with memories and a recogniser trained on the whole reference, built on first need.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from flywheel.checks.appearance import Belief, Vocabulary, check_appearance
from flywheel.checks.confident import Probabilities, class_thresholds, fit_temperature, softmax
from flywheel.checks.cross_view import View, check_key
from flywheel.checks.instruction import check_instruction
from flywheel.checks.knowledge import check_knowledge, judges_by_object
from flywheel.checks.label_error import check_label_errors, yield_to_rules
from flywheel.checks.margins import ParameterMargin, smallest_margin
from flywheel.checks.memories import fit_memories, out_of_fold_scores
from flywheel.checks.parser import ParsedInstruction, Unreadable, parse_instruction
from flywheel.checks.physical import check_physical
from flywheel.checks.pooling import group_mean
from flywheel.checks.recognition import ObjectRecogniser, out_of_fold_probabilities
from flywheel.checks.results import CheckResult, Criterion, SampleReport
from flywheel.checks.triplets import Embeddings, Triplet
from scanhd.arrays import FloatArray, IntArray
from scanhd.errors import InvalidConfigurationError
from scanhd.profile import Level, SensorProfile
from scanhd.recommender import ScanHDRecommender
from scanhd.splits import key_folds
from scanhd.training import TrainingConfig


@dataclass(frozen=True)
class CheckerConfig:
    """Settings of the checker; the thresholds were set on the default world (see tests)."""

    folds: int = 5
    memories: TrainingConfig = field(default_factory=lambda: TrainingConfig(dim=4096, epochs=10))
    """The memories' hyperparameters: D = 4,096 and 10 epochs score as well out of sample as
    the deployed 10,000 and 20 at a quarter of the time."""
    min_object_share: float = 0.1
    """Belief the objects having a target must hold for it to fit the photo."""
    min_recognition_confidence: float = 0.9
    """Belief the likeliest object must hold, pooled over the views of a key, before the checks
    that depend on the object seen (appearance, knowledge) judge by it. Chosen on a validation
    world (seed 1; the default world is seed 0), out of fold by key: the smallest threshold on a
    0.05 grid at which the recognised keys are right 99% of the time (106 of 107 keys at 90%;
    98% at 85%), so a wrong recognition alarms on about 1% of keys."""
    min_label_confidence: float = 0.9
    """Probability a disagreeing level needs for a label-issue candidate to fail."""
    min_view_agreement: float = 0.4
    """Share of a key's views the most common prediction of every parameter must reach."""
    seed: int = 0


@dataclass(frozen=True)
class _Judged:
    """What the checks need about the triplets of one call, row ``i`` for triplet ``i``."""

    beliefs: Sequence[Belief]
    probabilities: list[Probabilities]
    """Per parameter ``(n, k_p)``, pooled over the views of a key sharing a configuration."""
    predicted: IntArray
    """``(n, P)`` level indices the memories give each view on its own."""
    margins: list[ParameterMargin | None]
    """The memories' closest call on each view."""


class ConsistencyChecker:
    """Check triplets against a fitted reference; see the module docstring."""

    def __init__(self, profile: SensorProfile, config: CheckerConfig | None = None) -> None:
        self.profile = profile
        self.config = config or CheckerConfig()

    def fit(self, reference: Sequence[Triplet], embeddings: Embeddings) -> ConsistencyChecker:
        """Learn from ``reference`` and its embeddings; needs at least two distinct keys."""
        if len(reference) != len(embeddings):
            raise ValueError(f"{len(reference)} triplets but {len(embeddings)} embedding rows")
        self._reference = tuple(reference)
        self._images = embeddings.images
        self._distinct_texts, self._text_of_row = distinct_rows(embeddings.texts)
        self._labels = level_indices(self.profile, reference)
        keys = [_key(triplet) for triplet in reference]
        if len(set(keys)) < 2:
            raise ValueError("a reference needs at least two keys to score out of sample")
        folds = key_folds(keys, self.config.folds, self.config.seed)
        self._object_labels, self._object_oof = out_of_fold_probabilities(
            embeddings.images, [triplet.object for triplet in reference], folds
        )
        self._scores_oof = out_of_fold_scores(
            self.profile, embeddings, self._labels, folds, self.config.memories
        )
        self.temperature_ = fit_temperature(self._scores_oof, self._labels)
        pooled = self._pooled(self._scores_oof, reference)
        valid = (self._labels >= 0).all(axis=1)
        self.thresholds_ = [
            class_thresholds(block[valid], self._labels[valid, k]) for k, block in enumerate(pooled)
        ]
        self._vocabulary = Vocabulary.from_reference(reference)
        self._row_of = {triplet.id: row for row, triplet in enumerate(reference)}
        self._rows_of_key: dict[str, list[int]] = {}
        for row, key in enumerate(keys):
            self._rows_of_key.setdefault(key, []).append(row)
        self._recogniser: ObjectRecogniser | None = None
        self._memories: ScanHDRecommender | None = None
        return self

    def __setstate__(self, state: dict[str, object]) -> None:
        embeddings = state.pop("_embeddings", None)
        self.__dict__.update(state)
        if isinstance(embeddings, Embeddings):  # a reference stored before texts were distinct
            self._images = embeddings.images
            self._distinct_texts, self._text_of_row = distinct_rows(embeddings.texts)

    def fit_whole(self) -> ConsistencyChecker:
        """Fit now what checking a triplet outside the reference needs (memories and object
        recogniser on the whole reference), which :meth:`check` would otherwise fit on first
        need: a checker handed to a process that must not fit arrives complete."""
        self._full_recogniser()
        self._full_memories()
        return self

    def reference_texts(self) -> dict[str, FloatArray]:
        """The embedding of each instruction of the reference: a triplet that repeats one is
        checked without encoding it again (a plant's instructions repeat)."""
        texts, text_of_row = self._distinct_texts, self._text_of_row
        return {
            triplet.instruction: texts[text_of_row[row]]
            for row, triplet in enumerate(self._reference)
        }

    def check(self, triplets: Sequence[Triplet], embeddings: Embeddings) -> list[SampleReport]:
        """One report per triplet, every criterion in :class:`Criterion` order."""
        if len(triplets) != len(embeddings):
            raise ValueError(f"{len(triplets)} triplets but {len(embeddings)} embedding rows")
        judged = self._judge(triplets, embeddings)
        labels = level_indices(self.profile, triplets)
        label_results = check_label_errors(
            self.profile,
            judged.probabilities,
            labels,
            self.thresholds_,
            _label_groups(triplets),
            self.config.min_label_confidence,
        )
        cross_results = self._cross_view(triplets, judged.predicted)
        parsed: dict[str, ParsedInstruction | Unreadable] = {}
        reports = []
        for row, triplet in enumerate(triplets):
            if triplet.instruction not in parsed:
                parsed[triplet.instruction] = parse_instruction(triplet.instruction)
            reading = parsed[triplet.instruction]
            target = _target(reading, triplet.slots)
            named = reading.object_id if isinstance(reading, ParsedInstruction) else None
            belief = judged.beliefs[row]
            knowledge = check_knowledge(
                reading,
                triplet.parameters,
                belief,
                self.config.min_object_share,
                self.config.min_recognition_confidence,
            )
            label_result = label_results[row]
            if (
                isinstance(reading, ParsedInstruction)
                and knowledge.passed
                and not knowledge.skipped
                and judges_by_object(reading, belief, self.config.min_recognition_confidence)
            ):
                label_result = yield_to_rules(label_result, knowledge)
            results = {
                Criterion.INSTRUCTION: check_instruction(reading, triplet.slots),
                Criterion.APPEARANCE: check_appearance(
                    target,
                    named,
                    belief,
                    self._vocabulary,
                    self.config.min_object_share,
                    self.config.min_recognition_confidence,
                ),
                Criterion.CROSS_VIEW: cross_results[row],
                Criterion.PHYSICAL: check_physical(self.profile, triplet.parameters),
                Criterion.LABEL_ERROR: replace(label_result, margin=judged.margins[row]),
                Criterion.KNOWLEDGE: knowledge,
            }
            reports.append(SampleReport(triplet.id, tuple(results[name] for name in Criterion)))
        return reports

    def _judge(self, triplets: Sequence[Triplet], embeddings: Embeddings) -> _Judged:
        """Object beliefs and memory scores: out-of-fold for reference rows, else full fits."""
        known = np.array(
            [self._reference_row(t, embeddings, i) for i, t in enumerate(triplets)], np.int64
        )
        new = np.flatnonzero(known < 0)
        objects = np.zeros((len(triplets), len(self._object_labels)))
        objects[known >= 0] = self._object_oof[known[known >= 0]]
        scores = [
            np.zeros((len(triplets), block.shape[1]), np.float32) for block in self._scores_oof
        ]
        for block, oof in zip(scores, self._scores_oof, strict=True):
            block[known >= 0] = oof[known[known >= 0]]
        if new.size:
            fresh = embeddings.rows(new)
            objects[new] = self._full_recogniser().probabilities(fresh.images)
            for block, values in zip(
                scores, self._full_memories().scores(fresh.images, fresh.texts), strict=True
            ):
                block[new] = values
        pooled_objects = group_mean(objects, [_key(triplet) for triplet in triplets])
        beliefs = [
            dict(zip(self._object_labels, map(float, row), strict=True)) for row in pooled_objects
        ]
        predicted = np.stack([block.argmax(axis=1) for block in scores], axis=1).astype(np.int64)
        names = [spec.name for spec in self.profile.parameters]
        margins = [
            smallest_margin({name: block[row] for name, block in zip(names, scores, strict=True)})
            for row in range(len(triplets))
        ]
        return _Judged(beliefs, self._pooled(scores, triplets), predicted, margins)

    def _pooled(
        self, scores: Sequence[FloatArray], triplets: Sequence[Triplet]
    ) -> list[Probabilities]:
        groups = _label_groups(triplets)
        return [group_mean(softmax(block, self.temperature_), groups) for block in scores]

    def _reference_row(self, triplet: Triplet, embeddings: Embeddings, row: int) -> int:
        """The reference row of ``triplet`` when it is a reference sample unchanged, else -1."""
        reference = self._row_of.get(triplet.id, -1)
        if reference < 0 or self._reference[reference].instruction != triplet.instruction:
            return -1
        same = np.array_equal(self._images[reference], embeddings.images[row]) and np.array_equal(
            self._distinct_texts[self._text_of_row[reference]], embeddings.texts[row]
        )
        return reference if same else -1

    def _cross_view(self, triplets: Sequence[Triplet], predicted: IntArray) -> list[CheckResult]:
        """Check (iii) per key, over the batch's views and the reference's other views of it."""
        batch_ids = {triplet.id for triplet in triplets}
        views_of: dict[str, list[View]] = {}
        for row, triplet in enumerate(triplets):
            if triplet.key is None:
                continue
            views_of.setdefault(triplet.key, []).append(
                View(triplet.id, triplet.parameters, self._decode(predicted[row]))
            )
        reference_predictions = np.stack(
            [block.argmax(axis=1) for block in self._scores_oof], axis=1
        ).astype(np.int64)
        for key, views in views_of.items():
            for row in self._rows_of_key.get(key, []):
                other = self._reference[row]
                if other.id not in batch_ids:
                    views.append(
                        View(other.id, other.parameters, self._decode(reference_predictions[row]))
                    )
        by_id: dict[str, CheckResult] = {
            triplet.id: CheckResult.skip(
                Criterion.CROSS_VIEW, "no key", "no key given, so no other views to compare"
            )
            for triplet in triplets
            if triplet.key is None
        }
        for key, views in views_of.items():
            by_id.update(check_key(key, views, self.config.min_view_agreement))
        return [by_id[triplet.id] for triplet in triplets]

    def _decode(self, indices: IntArray) -> dict[str, Level]:
        return {
            spec.name: spec.levels[int(index)]
            for spec, index in zip(self.profile.parameters, indices, strict=True)
        }

    def _full_recogniser(self) -> ObjectRecogniser:
        if self._recogniser is None:
            labelled = [row for row, t in enumerate(self._reference) if t.object is not None]
            self._recogniser = ObjectRecogniser(self._object_labels).fit(
                self._images[labelled],
                [str(self._reference[row].object) for row in labelled],
            )
        return self._recogniser

    def _full_memories(self) -> ScanHDRecommender:
        if self._memories is None:
            valid = np.flatnonzero((self._labels >= 0).all(axis=1))
            self._memories = fit_memories(
                self.profile,
                Embeddings(self._images[valid], self._distinct_texts[self._text_of_row[valid]]),
                self._labels[valid],
                self.config.memories,
            )
        return self._memories


def distinct_rows(values: FloatArray) -> tuple[FloatArray, IntArray]:
    """The distinct rows of ``values`` (bit for bit, in order of first appearance) and each
    row's index among them. A plant's instructions repeat: a reference of 4,600 samples holds a
    few instruction embeddings, not 4,600 copies of them (44 of its 100 MB on the default world).
    """
    index_of: dict[bytes, int] = {}
    first_rows: list[int] = []
    of_row = np.empty(len(values), dtype=np.int64)
    for row, value in enumerate(values):
        index = index_of.setdefault(value.tobytes(), len(index_of))
        if index == len(first_rows):
            first_rows.append(row)
        of_row[row] = index
    return values[first_rows], of_row


def level_indices(profile: SensorProfile, triplets: Sequence[Triplet]) -> IntArray:
    """``(n, P)`` level index of every parameter, -1 where the value is not a level."""
    out = np.full((len(triplets), len(profile.parameters)), -1, dtype=np.int64)
    for row, triplet in enumerate(triplets):
        for k, spec in enumerate(profile.parameters):
            try:
                out[row, k] = spec.index_of(triplet.parameters.get(spec.name))
            except InvalidConfigurationError:
                continue
    return out


def _key(triplet: Triplet) -> str:
    """The key, or one of the triplet's own when it has none (it then has no other views)."""
    return triplet.key if triplet.key is not None else f"#{triplet.id}"


def _label_groups(triplets: Sequence[Triplet]) -> list[tuple[str, str]]:
    """The views that share a label: same key and the same configuration."""
    return [
        (_key(t), json.dumps(dict(t.parameters), sort_keys=True, default=str)) for t in triplets
    ]


def _target(
    reading: ParsedInstruction | Unreadable, slots: Mapping[str, object] | None
) -> str | None:
    """The target the instruction names, else the labelled one when the text is unreadable."""
    if isinstance(reading, ParsedInstruction):
        return reading.slots.target
    given = (slots or {}).get("target")
    return given if isinstance(given, str) and given.strip() else None
