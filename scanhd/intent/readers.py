"""Readers of the intent slots, the object and the target's surface, learned from training triplets.

- Each slot of :data:`~scanhd.intent.annotations.READ_SLOTS` is read from the instruction
  embedding by a multinomial logistic regression over the distinct training instructions (the
  views of a key share one). The embedding's first part (the sentence embedding, when the
  encoder also gives a lexical part) is weighted by ``semantic_weight`` so that the regression
  can lean on single words ("entire", "just") that the sentence embedding blurs.
- A phrase slot (the target region) is also matched against the embeddings of its known values:
  ``softmax(cos(e_t, e_v) / phrase_temperature)``, combined with the regression as a weighted
  geometric mean (weight ``phrase_weight``). A region seen on a single key is then still read,
  where a regression with one example per class is not.
- The object is read from the photo by linear discriminant analysis (shrunk pooled covariance),
  and from the instruction by a logistic regression (an operator often names the part); the two
  are fused as independent evidence, ``p(o | photo) p(o | text) / p(o)``. With ``relit_views``
  the discriminant also learns from each training photo under that many generic room-light
  changes (:mod:`scanhd.encoders.relighting`), so that it leans less on what a light changes.
- Target and object are read together: ``p(t, o) ~ p(t) p(o) C[t, o]``, with ``C`` how likely
  region ``t`` exists on object ``o``: 1 for a pair training has seen, else ``k_t / O`` for a
  region seen on ``k_t`` of the ``O`` objects. A generic region ("top surface"), seen on most
  objects, stays possible on every one; a region named on one object only ("solder joints")
  makes the photo's other candidates unlikely, which the photo alone, under a dim light, cannot.
  On validation keys of the default world this gave 86.3 average and 66.3 all-five Exact against
  85.6 and 61.5 with the two read independently.
- The target's surface is ``sum_{t, o} p(t, o) S[t, o]`` with ``S`` the training surfaces of
  each (target, object) pair; a pair never seen falls back to the target's surfaces when the
  target was only seen on one object (a region of that object) and to the object's otherwise (a
  generic region takes the object's default surface). The target's size class is read the same
  way from the training sizes, falling back to the target's own sizes (a size belongs to the
  region, not to the object); data without sizes leaves it unread (a posterior of no values).

Every learned piece is kept as arrays (coefficients, intercepts, tables), so a model file holds
it without pickling. The defaults were chosen on validation keys carved from the training side
of the default world (seeds 0-2, the evaluation report's choices table).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from scanhd.arrays import FloatArray
from scanhd.errors import NotFittedError
from scanhd.intent.annotations import PHRASE_SLOTS, READ_SLOTS, Annotations

Modalities = Literal["both", "image", "text"]
OBJECT = "object"
SURFACE = "surface"
SIZE = "size"
FIELDS: tuple[str, ...] = (*READ_SLOTS, OBJECT, SURFACE, SIZE)
"""The fields a reader gives a posterior over, in this order."""

DEFAULT_SEMANTIC_WEIGHT = 0.3
"""Weight of the sentence embedding beside the lexical part: 0.3 gave 87.2 average and 63.6
all-five Exact on validation keys, 1.0 gave 86.3 and 59.8 (coverage is read from single words)."""
DEFAULT_REGULARISATION = 100.0
"""Inverse L2 strength ``C`` of the slot regressions: 100 read coverage and detail best of 1, 10
and 100 on validation keys (95.7% and 98.9% of the keys on the lexical part)."""
DEFAULT_PHRASE_WEIGHT = 0.8
DEFAULT_PHRASE_TEMPERATURE = 0.05
"""The phrase match: weight 0.8 and temperature 0.05 gave 86.3 average Exact on validation keys,
weight 0.5 85.5 and 1.0 84.7, temperature 0.1 83.7; the target was read right on 71-90% of the
validation keys (92-97% of those whose region training had seen) against 61-68% without it."""
OBJECT_TEXT_REGULARISATION = 10.0
"""``C`` of the object's regression on the instruction: of 10 and 100 on validation keys, 10
fused with the photo best (81-86% of single views right, against 76-85% for the photo alone)."""


@dataclass(frozen=True)
class Linear:
    """A softmax classifier kept as arrays: ``softmax(x @ weights.T + bias)`` ``(V,)`` columns."""

    weights: FloatArray
    """``(V, d)``"""
    bias: FloatArray
    """``(V,)``"""

    def probabilities(self, inputs: FloatArray) -> FloatArray:
        """``(n, d)`` -> ``(n, V)`` rows summing to 1."""
        return softmax(inputs @ self.weights.T + self.bias)

    @staticmethod
    def constant(probabilities: FloatArray, dim: int) -> Linear:
        """A classifier that answers ``probabilities`` ``(V,)`` whatever the input."""
        logits = np.log(np.maximum(probabilities, 1e-12)).astype(np.float32)
        return Linear(np.zeros((len(probabilities), dim), dtype=np.float32), logits)


class IntentReader:
    """Posteriors over each field of :data:`FIELDS` from photo and instruction embeddings.

    Args:
        semantic_weight: weight of the text embedding's first block when it has two.
        regularisation: ``C`` of the slot regressions.
        phrase_weight, phrase_temperature: how phrase slots combine the match with the
            regression (see the module docstring).
        modalities: ``both``, or ``image`` / ``text`` alone for the modality ablation: the other
            modality's readers answer what they say of no evidence (a slot regression the
            softmax of its intercepts, the photo the objects' training frequencies).
        relit_views: relit variants of each training photo the photo reader learns from
            beside the photo (the first of ``Annotations.relit_images``); 0: the photos only.
    """

    def __init__(
        self,
        semantic_weight: float = DEFAULT_SEMANTIC_WEIGHT,
        regularisation: float = DEFAULT_REGULARISATION,
        phrase_weight: float = DEFAULT_PHRASE_WEIGHT,
        phrase_temperature: float = DEFAULT_PHRASE_TEMPERATURE,
        modalities: Modalities = "both",
        relit_views: int = 0,
    ) -> None:
        self.semantic_weight = semantic_weight
        self.regularisation = regularisation
        self.phrase_weight = phrase_weight
        self.phrase_temperature = phrase_temperature
        self.modalities = modalities
        self.relit_views = relit_views

    def fit(
        self, image_embeddings: FloatArray, text_embeddings: FloatArray, annotations: Annotations
    ) -> IntentReader:
        """Learn every reader: ``(n, d_o)``, ``(n, d_t)`` and ``n`` annotations -> self."""
        n, text_dim = text_embeddings.shape
        if len(annotations) != n or image_embeddings.shape[0] != n:
            raise ValueError(f"annotations of {len(annotations)} samples for {n} embeddings")
        blocks = annotations.text_blocks or (text_dim,)
        if sum(blocks) != text_dim:
            raise ValueError(f"text blocks {blocks} do not add up to {text_dim}")
        weights = np.ones(text_dim, dtype=np.float32)
        if len(blocks) > 1:
            weights[: blocks[0]] = self.semantic_weight
        self.text_weights_ = weights
        raw = text_embeddings.astype(np.float32)
        self.vocabularies_: dict[str, tuple[str, ...]] = {}
        self.text_readers_: dict[str, Linear] = {}
        self.phrases_: dict[str, FloatArray] = {}
        for name in READ_SLOTS:
            values = annotations.slots[name]
            self.text_readers_[name] = self._text_reader(name, raw * weights, values)
            if name in PHRASE_SLOTS:
                self.phrases_[name] = self._phrase_matrix(name, annotations.phrases, raw.shape[1])
        objects = annotations.objects
        self.text_readers_[OBJECT] = self._text_reader(
            OBJECT, raw, objects, OBJECT_TEXT_REGULARISATION
        )
        self.object_prior_ = _frequencies(objects, self.vocabularies_[OBJECT])
        self.photo_reader_ = self._photo_reader(image_embeddings, objects, annotations.relit_images)
        self.compatibility_ = self._compatibility(annotations)
        surfaces = annotations.surfaces
        if not any(value is not None for value in surfaces):
            raise ValueError("no training sample has a surface")
        self.surface_table_ = self._attribute_table(SURFACE, surfaces, annotations, by_object=True)
        self.size_table_ = self._attribute_table(
            SIZE, annotations.size_column(), annotations, by_object=False
        )
        return self

    def read_texts(self, text_embeddings: FloatArray) -> FloatArray:
        """The instruction's side: ``(n, d_t)`` -> ``(n, W_t)``, every text posterior side by side.

        Split from :meth:`combine` so that the posteriors of an instruction that repeats can be
        cached; :meth:`text_widths` says where each lies.
        """
        self._check_fitted()
        raw = text_embeddings.astype(np.float32)
        weighted = raw * self.text_weights_
        parts = []
        for name in (*READ_SLOTS, OBJECT):
            reader = self.text_readers_[name]
            if self.modalities == "image":
                reader = Linear.constant(self._prior(name), raw.shape[1])
            # The object is named by whole phrases, which the sentence embedding keeps.
            posterior = reader.probabilities(raw if name == OBJECT else weighted)
            if name in self.phrases_ and self.modalities != "image":
                posterior = self._with_phrases(posterior, raw, self.phrases_[name])
            parts.append(posterior)
        return np.concatenate(parts, axis=1).astype(np.float32)

    def read_images(self, image_embeddings: FloatArray) -> FloatArray:
        """The photo's side: ``(n, d_o)`` -> ``(n, O)`` object posterior."""
        self._check_fitted()
        if self.modalities == "text":
            return np.tile(self.object_prior_, (image_embeddings.shape[0], 1))
        return self.photo_reader_.probabilities(image_embeddings.astype(np.float32))

    def combine(self, image_side: FloatArray, text_side: FloatArray) -> dict[str, FloatArray]:
        """Every field's posterior ``(n, V_f)`` from the outputs of the two ``read_*`` calls."""
        self._check_fitted()
        posteriors: dict[str, FloatArray] = {}
        start = 0
        for name, width in zip((*READ_SLOTS, OBJECT), self.text_widths(), strict=True):
            posteriors[name] = text_side[:, start : start + width]
            start += width
        fused = image_side * posteriors[OBJECT] / np.maximum(self.object_prior_, 1e-12)
        joint = np.einsum(
            "nt,no,to->nto", posteriors["target"], fused.astype(np.float32), self.compatibility_
        )
        joint /= np.maximum(joint.sum(axis=(1, 2), keepdims=True), 1e-30)
        posteriors["target"] = joint.sum(axis=2).astype(np.float32)
        posteriors[OBJECT] = joint.sum(axis=1).astype(np.float32)
        posteriors[SURFACE] = np.einsum("nto,tos->ns", joint, self.surface_table_).astype(
            np.float32
        )
        posteriors[SIZE] = np.einsum("nto,tos->ns", joint, self.size_table_).astype(np.float32)
        return posteriors

    def read(
        self, image_embeddings: FloatArray, text_embeddings: FloatArray
    ) -> dict[str, FloatArray]:
        """Every field's posterior for ``n`` pairs."""
        return self.combine(self.read_images(image_embeddings), self.read_texts(text_embeddings))

    def text_widths(self) -> list[int]:
        """Widths of the text posteriors in :meth:`read_texts`' columns."""
        return [len(self.vocabularies_[name]) for name in (*READ_SLOTS, OBJECT)]

    def sizes(self) -> dict[str, int]:
        """Number of values of every field."""
        self._check_fitted()
        return {name: len(self.vocabularies_[name]) for name in FIELDS}

    def state(self) -> dict[str, np.ndarray]:
        """Learned arrays, for saving (vocabularies as unicode arrays)."""
        self._check_fitted()
        arrays: dict[str, np.ndarray] = {
            "text_weights": self.text_weights_,
            "object_prior": self.object_prior_,
            "surface_table": self.surface_table_,
            "size_table": self.size_table_,
            "compatibility": self.compatibility_,
            "photo.weights": self.photo_reader_.weights,
            "photo.bias": self.photo_reader_.bias,
            "settings": np.array(
                [self.semantic_weight, self.phrase_weight, self.phrase_temperature],
                dtype=np.float64,
            ),
        }
        for name, vocabulary in self.vocabularies_.items():
            arrays[f"vocabulary.{name}"] = np.array(vocabulary, dtype=np.str_)
        for name, reader in self.text_readers_.items():
            arrays[f"text.{name}.weights"] = reader.weights
            arrays[f"text.{name}.bias"] = reader.bias
        for name, matrix in self.phrases_.items():
            arrays[f"phrases.{name}"] = matrix
        return arrays

    def load_state(self, arrays: Mapping[str, np.ndarray]) -> IntentReader:
        """Restore the arrays returned by :meth:`state`."""
        if "compatibility" not in arrays:
            raise ValueError(
                "the readers were saved by an earlier version of the slots encoding (before the "
                "target's size and the joint reading of target and object): retrain the model"
            )
        settings = arrays["settings"]
        wanted = [self.semantic_weight, self.phrase_weight, self.phrase_temperature]
        if not np.allclose(settings, wanted):
            raise ValueError(f"the readers were trained with settings {settings.tolist()}")
        self.text_weights_ = arrays["text_weights"].astype(np.float32)
        self.object_prior_ = arrays["object_prior"].astype(np.float32)
        self.surface_table_ = arrays["surface_table"].astype(np.float32)
        self.size_table_ = arrays["size_table"].astype(np.float32)
        self.compatibility_ = arrays["compatibility"].astype(np.float32)
        self.photo_reader_ = Linear(
            arrays["photo.weights"].astype(np.float32), arrays["photo.bias"].astype(np.float32)
        )
        self.vocabularies_ = {
            name: tuple(str(value) for value in arrays[f"vocabulary.{name}"]) for name in FIELDS
        }
        self.text_readers_ = {
            name: Linear(
                arrays[f"text.{name}.weights"].astype(np.float32),
                arrays[f"text.{name}.bias"].astype(np.float32),
            )
            for name in (*READ_SLOTS, OBJECT)
        }
        self.phrases_ = {
            name: arrays[f"phrases.{name}"].astype(np.float32)
            for name in PHRASE_SLOTS
            if f"phrases.{name}" in arrays
        }
        return self

    def _text_reader(
        self,
        name: str,
        texts: FloatArray,
        values: Sequence[str | None],
        regularisation: float | None = None,
    ) -> Linear:
        known = [row for row, value in enumerate(values) if value is not None]
        if not known:
            raise ValueError(f"no training sample has a value for {name}")
        vocabulary = tuple(sorted({str(values[row]) for row in known}))
        self.vocabularies_[name] = vocabulary
        if len(vocabulary) == 1:
            return Linear.constant(np.ones(1, dtype=np.float32), texts.shape[1])
        # The views of a key repeat one instruction: each distinct (text, value) once.
        distinct: dict[tuple[bytes, str], int] = {}
        for row in known:
            distinct.setdefault((texts[row].tobytes(), str(values[row])), row)
        inputs = texts[list(distinct.values())].astype(np.float64)
        basis = _row_space(inputs)
        # Imported on fitting only: a fitted reader is arrays, and commands that load models or
        # none start seconds sooner without scikit-learn.
        from sklearn.linear_model import LogisticRegression

        model = LogisticRegression(C=regularisation or self.regularisation, max_iter=3000)
        model.fit(inputs @ basis.T, [str(values[row]) for row in distinct.values()])
        return _as_linear(model.coef_ @ basis, model.intercept_, model.classes_, vocabulary)

    def _photo_reader(
        self, images: FloatArray, objects: Sequence[str | None], relit: FloatArray | None
    ) -> Linear:
        vocabulary = self.vocabularies_[OBJECT]
        known = [row for row, value in enumerate(objects) if value is not None]
        if len(vocabulary) == 1:
            return Linear.constant(np.ones(1, dtype=np.float32), images.shape[1])
        labels = [str(objects[row]) for row in known]
        inputs = images[known].astype(np.float64)
        if self.relit_views:
            available = 0 if relit is None else relit.shape[1]
            if relit is None or available < self.relit_views:
                raise ValueError(
                    f"the photo reader learns from {self.relit_views} relit variants of each "
                    f"training photo; the annotations carry {available}"
                )
            variants = relit[known, : self.relit_views].reshape(-1, images.shape[1])
            inputs = np.concatenate([inputs, variants.astype(np.float64)])
            labels += [label for label in labels for _ in range(self.relit_views)]
        # Standardised first: the shrinkage pulls the covariance towards a scaled identity.
        mean, std = inputs.mean(axis=0), np.where(inputs.std(axis=0) > 1e-9, inputs.std(axis=0), 1)
        from sklearn.discriminant_analysis import LinearDiscriminantAnalysis  # see _text_reader

        model = LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto")
        model.fit((inputs - mean) / std, labels)
        # x -> ((x - mean) / std) @ coef.T + b folds into one affine map of x.
        coef = model.coef_ / std
        intercept = model.intercept_ - coef @ mean
        return _as_linear(coef, intercept, model.classes_, vocabulary)

    def _phrase_matrix(
        self, name: str, phrases: Mapping[str, FloatArray], text_dim: int
    ) -> FloatArray:
        """Unit rows of the phrase embeddings, one per value (zero where none)."""
        vocabulary = self.vocabularies_[name]
        matrix = np.zeros((len(vocabulary), text_dim), dtype=np.float32)
        for row, value in enumerate(vocabulary):
            if value in phrases:
                matrix[row] = np.asarray(phrases[value], dtype=np.float32)
        norms = np.linalg.norm(matrix, axis=1, keepdims=True)
        unit: FloatArray = (matrix / np.maximum(norms, 1e-12)).astype(np.float32)
        return unit

    def _with_phrases(
        self, posterior: FloatArray, texts: FloatArray, phrases: FloatArray
    ) -> FloatArray:
        unit = texts / np.maximum(np.linalg.norm(texts, axis=1, keepdims=True), 1e-12)
        match = softmax(unit @ phrases.T / np.float32(self.phrase_temperature))
        weight = np.float32(self.phrase_weight)
        mixed = np.exp(
            weight * np.log(np.maximum(match, 1e-12))
            + (1 - weight) * np.log(np.maximum(posterior, 1e-12))
        )
        return _normalise(mixed)

    def _compatibility(self, annotations: Annotations) -> FloatArray:
        """``C`` ``(T, O)``: 1 for a (target, object) pair training has seen, else the share of
        the objects the target was seen on."""
        targets, objects = self.vocabularies_["target"], self.vocabularies_[OBJECT]
        seen = np.zeros((len(targets), len(objects)), dtype=np.float32)
        for target, obj in zip(annotations.slots["target"], annotations.objects, strict=True):
            if target is not None and obj is not None:
                seen[targets.index(target), objects.index(obj)] = 1.0
        share = seen.sum(axis=1, keepdims=True) / len(objects)
        compatibility: FloatArray = np.where(seen > 0, 1.0, share).astype(np.float32)
        return compatibility

    def _attribute_table(
        self,
        name: str,
        values: Sequence[str | None],
        annotations: Annotations,
        *,
        by_object: bool,
    ) -> FloatArray:
        """``(T, O, V)``: the distribution of an attribute of the target region (its surface,
        its size) for each (target, object) pair, with the back-off of the module docstring;
        ``by_object`` lets a region seen on several objects take the object's distribution."""
        vocabulary = tuple(sorted({value for value in values if value is not None}))
        self.vocabularies_[name] = vocabulary
        targets, objects = self.vocabularies_["target"], self.vocabularies_[OBJECT]
        counts = np.zeros((len(targets), len(objects), len(vocabulary)), dtype=np.float64)
        for target, obj, value in zip(
            annotations.slots["target"], annotations.objects, values, strict=True
        ):
            if target is not None and obj is not None and value is not None:
                counts[targets.index(target), objects.index(obj), vocabulary.index(value)] += 1
        by_target, by_object_counts = counts.sum(axis=1), counts.sum(axis=0)
        table = np.zeros_like(counts)
        for t in range(len(targets)):
            on_one_object = (counts[t].sum(axis=1) > 0).sum() <= 1
            for o in range(len(objects)):
                if counts[t, o].sum() > 0:
                    table[t, o] = counts[t, o]
                elif (on_one_object or not by_object) and by_target[t].sum() > 0:
                    table[t, o] = by_target[t]
                elif by_object and by_object_counts[o].sum() > 0:
                    table[t, o] = by_object_counts[o]
                else:
                    table[t, o] = counts.sum(axis=(0, 1))
        totals = table.sum(axis=2, keepdims=True)
        shares: FloatArray = (table / np.maximum(totals, 1e-12)).astype(np.float32)
        return shares

    def _prior(self, name: str) -> FloatArray:
        reader = self.text_readers_[name]
        return softmax(reader.bias[None, :])[0] if name != OBJECT else self.object_prior_

    def _check_fitted(self) -> None:
        if not hasattr(self, "text_readers_"):
            raise NotFittedError("the intent reader is not fitted; call fit() first")


def _row_space(inputs: np.ndarray) -> np.ndarray:
    """An orthonormal basis ``(r, d)`` of the span of the rows of ``inputs`` ``(m, d)``.

    With fewer distinct instructions than dimensions, the L2-penalised optimum of a logistic
    regression lies in that span: fitting on the inputs' coordinates in the basis gives the same
    weights many times faster. From the ``(m, m)`` Gram matrix, which is cheaper than an SVD of
    the inputs when ``m`` is much smaller than ``d``.
    """
    values, vectors = np.linalg.eigh(inputs @ inputs.T)
    keep = values > values.max() * 1e-10
    basis: np.ndarray = (vectors[:, keep] / np.sqrt(values[keep])).T @ inputs
    return basis


def softmax(logits: FloatArray) -> FloatArray:
    """Row-wise softmax ``(n, V)`` -> ``(n, V)``."""
    shifted = np.exp(logits - logits.max(axis=1, keepdims=True))
    out: FloatArray = (shifted / shifted.sum(axis=1, keepdims=True)).astype(np.float32)
    return out


def _normalise(values: FloatArray) -> FloatArray:
    out: FloatArray = (values / np.maximum(values.sum(axis=1, keepdims=True), 1e-12)).astype(
        np.float32
    )
    return out


def _frequencies(values: Sequence[str | None], vocabulary: tuple[str, ...]) -> FloatArray:
    counts = np.array([sum(v == value for v in values) for value in vocabulary], dtype=np.float32)
    shares: FloatArray = (counts / counts.sum()).astype(np.float32)
    return shares


def _as_linear(
    coef: np.ndarray, intercept: np.ndarray, classes: np.ndarray, vocabulary: tuple[str, ...]
) -> Linear:
    """A scikit-learn linear classifier's decision function as :class:`Linear` over
    ``vocabulary``; a class it never saw gets no mass. Two classes have one decision column
    ``z``, which is the softmax of ``(-z/2, z/2)``."""
    if coef.shape[0] == 1:
        coef = np.concatenate([-coef / 2, coef / 2])
        intercept = np.concatenate([-intercept / 2, intercept / 2])
    weights = np.zeros((len(vocabulary), coef.shape[1]), dtype=np.float32)
    bias = np.full(len(vocabulary), -1e4, dtype=np.float32)
    for row, label in enumerate(classes):
        column = vocabulary.index(str(label))
        weights[column], bias[column] = coef[row], intercept[row]
    return Linear(weights, bias)
