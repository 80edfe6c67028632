"""The ScanHD recommender: one shared hypervector, one associative memory per parameter.

``(e_o, e_t)`` -> :class:`~scanhd.hd.encoding.BindingEncoder` -> ``h`` -> for each parameter of
the sensor profile, the cosine similarity to its class hypervectors (read from the segments
that decide the parameter, or with ``readouts="whole"`` from all of ``h``, see
:mod:`scanhd.hd.readout`) -> each parameter's argmax
or, with an ``unknown_penalty``, the configuration of the largest summed similarity
(:class:`~scanhd.hd.configurations.ConfigurationSet`). The scores are reported with the margin
by which each chosen level leads.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from scanhd.arrays import BoolArray, FloatArray, IntArray
from scanhd.errors import NotFittedError
from scanhd.hd.configurations import ConfigurationSet
from scanhd.hd.encoding import BindingEncoder
from scanhd.hd.memory import AssociativeMemory
from scanhd.hd.readout import READOUTS, Readout, ReadoutMemory
from scanhd.hyperparameters import Hyperparameters
from scanhd.intent.annotations import Annotations
from scanhd.intent.encoder import IntentEncoder
from scanhd.profile import Driver, Level, SensorProfile

READOUT_OF_DRIVER: dict[Driver, Readout] = {
    "instruction": "instruction",
    "observation": "observation",
    "both": "whole",
}
"""The readout of a parameter by what its profile says drives it."""

DEFAULT_REVIEW_PRECISION = 0.98
"""Calibration target: predictions whose margin clears the threshold are right this often
(where the margin can tell right from wrong; see :func:`margin_threshold`)."""


@dataclass(frozen=True)
class ParameterChoice:
    """The recommended level of one parameter, with every level's similarity."""

    value: Level
    scores: dict[str, float]
    margin: float
    """How much the configuration's score would lose with another level of this parameter
    (see :class:`~scanhd.hd.configurations.ConfigurationSet`); with ``unknown_penalty`` 0, the
    best minus the second-best similarity."""

    def to_json(self) -> dict[str, Any]:
        return {"value": self.value, "scores": self.scores, "margin": self.margin}


@dataclass(frozen=True)
class Recommendation:
    """A full configuration for one photo and instruction."""

    parameters: dict[str, ParameterChoice]
    review_recommended: bool
    uncertainty: float = 0.0
    """The largest shortfall of a margin below its parameter's review threshold, as a share of
    that threshold: 0 when no margin is below its threshold, 1 at margin 0."""

    def to_json(self, model_version: str) -> dict[str, Any]:
        """The recommendation JSON shared by the CLI and the HTTP service."""
        return {
            "model_version": model_version,
            "parameters": {name: choice.to_json() for name, choice in self.parameters.items()},
            "review_recommended": self.review_recommended,
        }


class ScanHDRecommender:
    """Recommend every parameter of a sensor profile from photo and instruction embeddings.

    Args:
        profile: the sensor profile whose parameters are predicted.
        hyperparameters: dimension, encoding, training and decoding of the model (see
            :class:`~scanhd.hyperparameters.Hyperparameters`). With ``unknown_penalty`` 0 each
            parameter is decoded on its own, else jointly
            (:class:`~scanhd.hd.configurations.ConfigurationSet`). ``readouts="by_driver"``
            reads each parameter's memory from the segments its profile's ``driven_by`` names
            (:data:`READOUT_OF_DRIVER`); the slots encoding always reads the whole hypervector.
            The ``slots`` encoding reads the intent slots, the object and the surface from the
            embeddings and encodes them as role-filler hypervectors
            (:class:`~scanhd.intent.encoder.IntentEncoder`; training needs annotations);
            ``projection`` projects the embeddings themselves
            (:class:`~scanhd.hd.encoding.BindingEncoder`, which ``binding``,
            ``unimodal_share`` and ``image_offset`` configure).
    """

    encoder_: BindingEncoder | IntentEncoder
    update_weights_: FloatArray
    """The update weights ``(n, W)`` of the samples the last :meth:`partial_fit` learned, one
    column per view of every memory in profile order (``W = P`` when every parameter reads the
    whole hypervector; see :meth:`~scanhd.hd.readout.ReadoutMemory.partial_fit`); what
    :meth:`unlearn` takes to subtract them again."""

    def __init__(self, profile: SensorProfile, hyperparameters: Hyperparameters) -> None:
        self.profile = profile
        self.hyperparameters = hyperparameters

    def fit(
        self,
        image_embeddings: FloatArray,
        text_embeddings: FloatArray,
        targets: IntArray,
        annotations: Annotations | None = None,
    ) -> ScanHDRecommender:
        """Reset and train. ``(n, d_o)``, ``(n, d_t)``, ``(n, P)`` level indices -> self.

        The slots encoding learns its readers from ``annotations`` of the same ``n`` samples.
        """
        hypervectors = self._initialise(image_embeddings, text_embeddings, annotations)
        return self._train(hypervectors, targets)

    def fit_encoded(
        self,
        encoder: BindingEncoder | IntentEncoder,
        hypervectors: FloatArray,
        targets: IntArray,
    ) -> ScanHDRecommender:
        """Reset and train the memories on ``(n, D)`` hypervectors a fitted ``encoder`` made.

        The encoder is kept as it is: a retrain on samples its readers cannot learn from (no
        annotations) keeps the parent's, and the evaluation's capacity check feeds the memories
        the true slots and surface (:meth:`~scanhd.intent.encoder.IntentEncoder.encode_posteriors`).
        """
        expected = IntentEncoder if self.hyperparameters.encoding == "slots" else BindingEncoder
        if not isinstance(encoder, expected):
            raise ValueError(
                f"the {self.hyperparameters.encoding} encoding needs a {expected.__name__}"
            )
        self.encoder_ = encoder
        self._reset_memories()
        return self._train(hypervectors, targets)

    def fit_on_encoder_of(
        self,
        parent: ScanHDRecommender,
        image_embeddings: FloatArray,
        text_embeddings: FloatArray,
        targets: IntArray,
    ) -> ScanHDRecommender:
        """Reset and train the memories on pairs encoded by ``parent``'s fitted encoder, which
        this model then shares: ``(n, d_o)``, ``(n, d_t)``, ``(n, P)`` -> self.

        A retrain on samples that teach the slots readers nothing keeps the parent's readers.
        """
        return self.fit_encoded(
            parent.encoder_, parent.encode(image_embeddings, text_embeddings), targets
        )

    def _train(self, hypervectors: FloatArray, targets: IntArray) -> ScanHDRecommender:
        """Single pass, then refinement epochs of every memory."""
        self._learn(hypervectors, targets)
        for k, memory in enumerate(self.memories_):
            memory.refine(hypervectors, np.asarray(targets)[:, k], self.hyperparameters.epochs)
        self._stack()
        return self

    def partial_fit(
        self,
        image_embeddings: FloatArray,
        text_embeddings: FloatArray,
        targets: IntArray,
        annotations: Annotations | None = None,
    ) -> ScanHDRecommender:
        """Single adaptive pass over new samples, keeping what was learned before; -> self.

        On an unfitted model the encoder is fitted on these samples first (with
        ``annotations`` for the slots encoding, whose readings of them are then made out of
        fold, as in :meth:`fit`); a fitted model's encoder stays as it is. The samples'
        update weights are kept in :attr:`update_weights_`.
        """
        if hasattr(self, "memories_"):
            hypervectors = self.encoder_.transform(image_embeddings, text_embeddings)
        else:
            hypervectors = self._initialise(image_embeddings, text_embeddings, annotations)
        self.update_weights_ = self._learn(hypervectors, targets)
        self._stack()
        return self

    def _initialise(
        self,
        image_embeddings: FloatArray,
        text_embeddings: FloatArray,
        annotations: Annotations | None,
    ) -> FloatArray:
        """Fit the encoder and reset the memories; -> the training hypervectors ``(n, D)``."""
        self.encoder_ = self._encoder()
        if isinstance(self.encoder_, IntentEncoder):
            if annotations is None:
                raise ValueError(
                    "the slots encoding learns to read the intent slots, the object and the "
                    "surface: training needs the samples' annotations"
                )
            hypervectors = self.encoder_.fit_transform(
                image_embeddings, text_embeddings, annotations
            )
        else:
            hypervectors = self.encoder_.fit(image_embeddings, text_embeddings).transform(
                image_embeddings, text_embeddings
            )
        self._reset_memories()
        return hypervectors

    def _reset_memories(self) -> None:
        self.memories_ = self._memories()
        self.review_thresholds_ = np.zeros(len(self.memories_), dtype=np.float32)
        self.configurations_ = self._configuration_set()

    def _learn(self, hypervectors: FloatArray, targets: IntArray) -> FloatArray:
        """The single adaptive pass shared by fit and partial_fit: -> the update weights."""
        targets = self._check_targets(targets, hypervectors)
        weights = np.concatenate(
            [m.partial_fit(hypervectors, targets[:, k]) for k, m in enumerate(self.memories_)], 1
        )
        self.configurations_.partial_fit(targets)
        return weights

    def unlearn(
        self,
        image_embeddings: FloatArray,
        text_embeddings: FloatArray,
        targets: IntArray,
        weights: FloatArray,
    ) -> None:
        """Subtract samples learned by :meth:`partial_fit` with the weights it returned."""
        self._check_fitted()
        hypervectors = self.encoder_.transform(image_embeddings, text_embeddings)
        targets = self._check_targets(targets, hypervectors)
        weights = np.asarray(weights, dtype=np.float32)
        widths = [memory.n_views for memory in self.memories_]
        if weights.shape != (len(targets), sum(widths)):
            raise ValueError(f"weights must have shape {(len(targets), sum(widths))}")
        ends = np.cumsum(widths)
        for k, memory in enumerate(self.memories_):
            memory.unlearn(hypervectors, targets[:, k], weights[:, ends[k] - widths[k] : ends[k]])
        self.configurations_.unlearn(targets)
        self._stack()

    def encode(self, image_embeddings: FloatArray, text_embeddings: FloatArray) -> FloatArray:
        """Hypervectors of ``n`` pairs: -> ``(n, D)``."""
        self._check_fitted()
        return self.encoder_.transform(image_embeddings, text_embeddings)

    def scores_from_hypervectors(self, hypervectors: FloatArray) -> list[FloatArray]:
        """Per parameter, the cosine similarity to each level: ``(n, D)`` -> P x ``(n, k_p)``.

        One matrix product against the stacked query matrices of all memories gives every
        score at once, divided by each query's norm
        (see :meth:`~scanhd.hd.readout.ReadoutMemory.query_matrix`).
        """
        self._check_fitted()
        # The query matrices give cosines for queries of a bipolar hypervector's norm sqrt(D);
        # a slots hypervector has its own norm, by which its products are divided.
        norms = np.linalg.norm(hypervectors, axis=1, keepdims=True)
        scale = np.float32(np.sqrt(self.hyperparameters.dim)) / np.maximum(norms, np.float32(1e-12))
        stacked = (hypervectors @ self._stacked.T) * scale
        return [stacked[:, part] for part in self._parts]

    def scores(self, image_embeddings: FloatArray, text_embeddings: FloatArray) -> list[FloatArray]:
        """Per parameter, ``(n, k_p)`` cosine similarities."""
        return self.scores_from_hypervectors(self.encode(image_embeddings, text_embeddings))

    def predict(self, image_embeddings: FloatArray, text_embeddings: FloatArray) -> IntArray:
        """Level indices ``(n, P)``."""
        return self.decode(self.scores(image_embeddings, text_embeddings))

    def decode(self, scores: list[FloatArray]) -> IntArray:
        """The configuration chosen from per-parameter scores: P x ``(n, k_p)`` -> ``(n, P)``."""
        return self.decide(scores)[0]

    def decide(self, scores: list[FloatArray]) -> tuple[IntArray, FloatArray]:
        """Chosen levels ``(n, P)`` and the margin of each choice ``(n, P)``."""
        self._check_fitted()
        return self.configurations_.decode(scores)

    def calibrate(
        self,
        image_embeddings: FloatArray,
        text_embeddings: FloatArray,
        targets: IntArray,
        precision: float = DEFAULT_REVIEW_PRECISION,
    ) -> FloatArray:
        """Set the review margin per parameter from held-out data and return them ``(P,)``.

        For each parameter, the threshold is the smallest margin above which the held-out
        predictions are right at least ``precision`` of the time; an answer below it on any
        parameter is flagged for review.
        """
        chosen, margins = self.decide(self.scores(image_embeddings, text_embeddings))
        targets = np.asarray(targets, dtype=np.int64)
        thresholds = [
            margin_threshold(margins[:, k], chosen[:, k] == targets[:, k], precision)
            for k in range(chosen.shape[1])
        ]
        self.review_thresholds_ = np.asarray(thresholds, dtype=np.float32)
        return self.review_thresholds_

    def copy_review_thresholds(self, source: ScanHDRecommender) -> ScanHDRecommender:
        """Flag answers by the review margins ``(P,)`` that ``source``'s :meth:`calibrate` set
        on held-out data, for a model trained on what ``source`` saw; -> self."""
        self._check_fitted()  # a later fit would reset them
        self.review_thresholds_ = source.review_thresholds_
        return self

    def recommend_from_scores(self, scores: list[FloatArray]) -> list[Recommendation]:
        """Turn per-parameter score blocks into :class:`Recommendation` objects."""
        results = []
        chosen, margins = self.decide(scores)
        for row in range(scores[0].shape[0]):
            choices = {}
            shortfall = 0.0
            for k, spec in enumerate(self.profile.parameters):
                values = scores[k][row]
                margin = float(margins[row, k])
                threshold = float(self.review_thresholds_[k])
                if margin < threshold:  # so threshold > 0: a chosen level never trails
                    shortfall = max(shortfall, min(1.0, (threshold - margin) / threshold))
                choices[spec.name] = ParameterChoice(
                    value=spec.levels[int(chosen[row, k])],
                    scores={
                        key: round(float(v), 6) for key, v in zip(spec.keys, values, strict=True)
                    },
                    margin=round(margin, 6),
                )
            results.append(Recommendation(choices, shortfall > 0, shortfall))
        return results

    def recommend(
        self, image_embeddings: FloatArray, text_embeddings: FloatArray
    ) -> list[Recommendation]:
        """Recommendations for ``n`` photo-instruction pairs."""
        return self.recommend_from_scores(self.scores(image_embeddings, text_embeddings))

    def state(self) -> dict[str, np.ndarray]:
        """Every learned array, for the artifact."""
        self._check_fitted()
        arrays = {f"encoder.{name}": value for name, value in self.encoder_.state().items()}
        for spec, memory in zip(self.profile.parameters, self.memories_, strict=True):
            arrays[f"memory.{spec.name}"] = memory.prototypes_
        arrays["readouts"] = self._readout_codes()
        arrays["review_thresholds"] = self.review_thresholds_
        for name, value in self.configurations_.state().items():
            arrays[f"configurations.{name}"] = value
        return arrays

    def load_state(self, arrays: dict[str, np.ndarray]) -> ScanHDRecommender:
        """Restore the arrays returned by :meth:`state`."""
        self.encoder_ = self._encoder()
        self.encoder_.load_state(
            {
                key.removeprefix("encoder."): v
                for key, v in arrays.items()
                if key.startswith("encoder.")
            }
        )
        self.memories_ = self._memories()
        # The profile says how each memory is read; a model trained while it said otherwise
        # (or saved before the readouts, when every memory read everything) would be misread.
        saved_readouts = arrays.get("readouts", np.zeros(len(self.memories_), dtype=np.int64))
        if not np.array_equal(saved_readouts, self._readout_codes()):
            raise ValueError(
                f"the model reads its memories as {self._readout_names(saved_readouts)}, "
                f"not as {self._readout_names(self._readout_codes())}"
            )
        for spec, memory in zip(self.profile.parameters, self.memories_, strict=True):
            prototypes = arrays[f"memory.{spec.name}"].astype(np.float32)
            if prototypes.shape != (len(spec.levels), self.hyperparameters.dim):
                raise ValueError(f"memory.{spec.name} has shape {prototypes.shape}")
            memory.load_prototypes(prototypes)
        self.review_thresholds_ = arrays["review_thresholds"].astype(np.float32)
        self.configurations_ = self._configuration_set()
        saved = {
            key.removeprefix("configurations."): v
            for key, v in arrays.items()
            if key.startswith("configurations.")
        }
        if saved:
            self.configurations_.load_state(saved)
        elif self.hyperparameters.unknown_penalty != 0:
            # A model saved before the joint decoding knows no configurations: it can only
            # decode each parameter on its own, as it was trained to.
            raise ValueError("no configurations saved for the joint decoding")
        self._stack()
        return self

    def _encoder(self) -> BindingEncoder | IntentEncoder:
        hyper = self.hyperparameters
        if hyper.encoding == "slots":
            return IntentEncoder(hyper.dim, hyper.seed, hyper.modalities, hyper.relit_views)
        return BindingEncoder(
            hyper.dim,
            hyper.binding,
            hyper.seed,
            hyper.modalities,
            hyper.unimodal_share,
            hyper.image_offset,
        )

    def _configuration_set(self) -> ConfigurationSet:
        """An empty set of known configurations with this model's penalty."""
        empty = np.zeros((0, len(self.profile.parameters)), dtype=np.int64)
        return ConfigurationSet(
            len(self.profile.parameters), self.hyperparameters.unknown_penalty
        ).fit(empty)

    def _memories(self) -> list[ReadoutMemory]:
        """One untrained memory per parameter, on the fitted encoder's segments."""
        segments = self.encoder_.segments()
        hyper = self.hyperparameters
        return [
            ReadoutMemory(
                AssociativeMemory(
                    len(spec.levels),
                    epochs=hyper.epochs,
                    batch_size=hyper.batch_size,
                    margin=hyper.margin,
                    seed=hyper.seed + k,
                ),
                segments,
                self._readout(spec.driven_by),
            )
            for k, spec in enumerate(self.profile.parameters)
        ]

    def _readout(self, driver: Driver) -> Readout:
        hyper = self.hyperparameters
        if hyper.encoding == "projection" and hyper.readouts == "by_driver":
            return READOUT_OF_DRIVER[driver]
        return "whole"

    def _readout_codes(self) -> IntArray:
        """Each memory's readout as its index in :data:`~scanhd.hd.readout.READOUTS` ``(P,)``."""
        return np.array([READOUTS.index(m.readout) for m in self.memories_], dtype=np.int64)

    def _readout_names(self, codes: IntArray) -> dict[str, str]:
        names = [READOUTS[int(code)] if 0 <= code < len(READOUTS) else "?" for code in codes]
        return dict(zip(self.profile.names, names, strict=False))

    def _stack(self) -> None:
        blocks, parts, start = [], [], 0
        for memory in self.memories_:
            blocks.append(memory.query_matrix())
            parts.append(slice(start, start + memory.n_classes))
            start += memory.n_classes
        self._stacked = np.ascontiguousarray(np.concatenate(blocks), dtype=np.float32)
        self._parts = parts

    def _check_fitted(self) -> None:
        if not hasattr(self, "memories_"):
            raise NotFittedError("the recommender is not trained; call fit() or load a model")

    def _check_targets(self, targets: IntArray, hypervectors: FloatArray) -> IntArray:
        targets = np.asarray(targets, dtype=np.int64)
        expected = (hypervectors.shape[0], len(self.profile.parameters))
        if targets.shape != expected:
            raise ValueError(f"targets must have shape {expected}, got {targets.shape}")
        return targets


def margin_threshold(margins: FloatArray, correct: BoolArray, precision: float) -> float:
    """Smallest margin ``t`` such that predictions with margin ``>= t`` are right ``>= precision``,
    but never one that flags (margin ``< t``) a larger share than the share that is wrong.

    Returns 0 when every prediction is right often enough. Without the cap, a parameter whose
    margin does not tell right from wrong needs a threshold above nearly every margin to reach
    the precision (measured in "Settings of the readers and the slot blocks",
    docs/experiments.md). When every prediction is wrong, every answer is flagged.
    """
    if margins.size == 0:
        return 0.0
    wrong = int(np.count_nonzero(~correct))
    ascending = np.sort(margins)
    cap = float(ascending[wrong]) if wrong < len(ascending) else float(ascending[-1]) + 1e-6
    return min(cap, _precise_threshold(margins, correct, precision))


def _precise_threshold(margins: FloatArray, correct: BoolArray, precision: float) -> float:
    order = np.argsort(margins)[::-1]
    sorted_margins, sorted_correct = margins[order], correct[order].astype(np.float64)
    running = np.cumsum(sorted_correct) / np.arange(1, len(order) + 1)
    # Scan from the most confident down; the last point still at the target precision is t.
    meets = np.flatnonzero(running >= precision)
    if meets.size == 0:
        return float(sorted_margins[0]) + 1e-6
    cut = meets[-1]
    if cut == len(order) - 1:
        return 0.0
    return float(sorted_margins[cut])
