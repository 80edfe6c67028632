"""Instruction-observation binding and random-projection sign encoding.

Turns a pair of embeddings ``(e_o, e_t)`` into one bipolar hypervector ``h``. Each modality is
standardised with statistics learned at fit time (sentence and photometric embeddings are far
from zero-mean, and a sign projection of uncentred vectors wastes most of its dimensions), then
projected by a seeded bipolar matrix. The binding ``B(e_o, e_t)`` comes in three forms:

- ``bundle``: ``sgn(E_o e_o + E_t e_t)``, the superposition of both projections before the sign;
  equal to a random-projection sign encoding of the concatenated embeddings.
- ``hadamard``: ``sgn(E_o e_o) * sgn(E_t e_t)``, the binding of the two modality hypervectors;
  its similarity kernel is the product of the per-modality kernels.
- ``both``: half of the dimensions carry the bundle and the other half the Hadamard binding, so
  the similarity is the mean of both kernels and the vector stays bipolar.

Before the binding, a share ``unimodal_share`` of the dimensions carries each modality's own
hypervector, unbound: ``sgn(E_t e_t)`` on the first half of that share, ``sgn(E_o e_o)`` on the
second, the binding on the rest. The similarity then adds each modality's kernel to the
binding's, so a memory can lean on the instruction alone where a parameter depends on it alone
(the sampling frequency follows the requested detail, whatever the photo shows) instead of
reading it through a photo that changes with every view.

The photo's projection is shifted by seeded random offsets before its sign, ``sgn(E_o e_o + b)``
with ``b ~ N(0, image_offset^2)`` per dimension: a sign projection through a random threshold
rather than through zero. The offsets pin part of the photo's dimensions to one sign, so the
photo moves fewer dimensions and weighs less against the instruction in every segment; on
validation keys that helped the measurement range (which the instruction decides) and the
all-five Exact most, while the photo alone reads the light intensity slightly worse.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from scanhd.arrays import FloatArray, IntArray
from scanhd.errors import NotFittedError
from scanhd.hd.ops import bind, random_bipolar, sign

Binding = Literal["bundle", "hadamard", "both"]
BINDINGS: tuple[Binding, ...] = ("bundle", "hadamard", "both")
Segment = Literal["instruction", "photo", "binding"]
"""The parts of a hypervector: the instruction alone, the photo alone, their binding."""
DEFAULT_BINDING: Binding = "both"
"""Half bundle, half Hadamard binding; chosen by the binding table of the evaluation report
(``scanhd evaluate``, "The evaluation protocol and the current report" in docs/experiments.md)."""
DEFAULT_IMAGE_OFFSET = 0.5
"""Offsets of standard deviation 0.5; chosen in "The projection encoding, in the order it was
made" (docs/experiments.md)."""
DEFAULT_UNIMODAL_SHARE = 0.5
"""A quarter of the dimensions for the instruction alone and a quarter for the photo alone;
chosen in "The projection encoding, in the order it was made" (docs/experiments.md)."""


class BindingEncoder:
    """Encode ``(image_embedding, text_embedding)`` pairs into ``D``-dimensional hypervectors.

    Args:
        dim: hypervector dimensionality ``D``.
        binding: one of :data:`BINDINGS`.
        seed: seed of the projection matrices; saved with the model.
        modalities: ``"both"``, ``"image"`` or ``"text"``; a single modality zeroes the other
            (used by the modality ablation).
        unimodal_share: share of the dimensions that carry the instruction and the photo
            unbound, half each; the binding fills the rest.
        image_offset: standard deviation of the random offsets added to the photo's projection
            before its sign; 0 projects through zero.
    """

    def __init__(
        self,
        dim: int = 10_000,
        binding: Binding = DEFAULT_BINDING,
        seed: int = 0,
        modalities: Literal["both", "image", "text"] = "both",
        unimodal_share: float = DEFAULT_UNIMODAL_SHARE,
        image_offset: float = DEFAULT_IMAGE_OFFSET,
    ) -> None:
        self.dim = dim
        self.binding = binding
        self.seed = seed
        self.modalities = modalities
        self.unimodal_share = unimodal_share
        self.image_offset = image_offset

    def fit(self, image_embeddings: FloatArray, text_embeddings: FloatArray) -> BindingEncoder:
        """Learn per-feature standardisation and draw the projections.

        ``image_embeddings`` ``(n, d_o)``, ``text_embeddings`` ``(n, d_t)``.
        """
        if self.binding not in BINDINGS:
            raise ValueError(f"binding must be one of {BINDINGS}, not {self.binding!r}")
        if self.modalities not in ("both", "image", "text"):
            raise ValueError(f"modalities must be both, image or text, not {self.modalities!r}")
        if not 0 <= self.unimodal_share < 1:
            raise ValueError(f"unimodal_share must lie in [0, 1), not {self.unimodal_share!r}")
        if not self.image_offset >= 0:
            raise ValueError(f"image_offset must be 0 or more, not {self.image_offset!r}")
        rng = np.random.default_rng(self.seed)
        self.image_mean_, self.image_scale_ = _standardisation(image_embeddings)
        self.text_mean_, self.text_scale_ = _standardisation(text_embeddings)
        self.image_projection_ = random_bipolar(self.dim, image_embeddings.shape[1], rng)
        self.text_projection_ = random_bipolar(self.dim, text_embeddings.shape[1], rng)
        # Drawn after the projections, so that the offsets leave them as they were without.
        offsets = rng.standard_normal(self.dim).astype(np.float32)
        self.image_offsets_ = (np.float32(self.image_offset) * offsets).astype(np.float32)
        self.layout_ = self._layout()
        self._prepare()
        return self

    def transform(self, image_embeddings: FloatArray, text_embeddings: FloatArray) -> FloatArray:
        """Encode ``n`` pairs: ``(n, d_o)``, ``(n, d_t)`` -> ``(n, D)`` bipolar float32."""
        image_part, text_part = self.project(image_embeddings, text_embeddings)
        return self.combine(image_part, text_part)

    def project(
        self, image_embeddings: FloatArray, text_embeddings: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Standardise and project each modality: -> two ``(n, D)`` real arrays.

        Split from :meth:`combine` so that a caller can cache the projection of an instruction
        that repeats.
        """
        return self.project_images(image_embeddings), self.project_texts(text_embeddings)

    def project_images(self, image_embeddings: FloatArray) -> FloatArray:
        """``(n, d_o)`` -> ``(n, D)`` real pre-sign projection of the photos."""
        self._check_fitted()
        if self.modalities == "text":
            return np.zeros((image_embeddings.shape[0], self.dim), dtype=np.float32)
        standard = (image_embeddings.astype(np.float32) - self.image_mean_) * self.image_scale_
        projected: FloatArray = (standard @ self._image_matrix + self.image_offsets_).astype(
            np.float32, copy=False
        )
        return projected

    def project_texts(self, text_embeddings: FloatArray) -> FloatArray:
        """``(n, d_t)`` -> ``(n, D)`` real pre-sign projection of the instructions."""
        self._check_fitted()
        if self.modalities == "image":
            return np.zeros((text_embeddings.shape[0], self.dim), dtype=np.float32)
        standard = (text_embeddings.astype(np.float32) - self.text_mean_) * self.text_scale_
        projected: FloatArray = (standard @ self._text_matrix).astype(np.float32, copy=False)
        return projected

    def combine(self, image_part: FloatArray, text_part: FloatArray) -> FloatArray:
        """Bind two ``(n, D)`` projections into ``(n, D)`` bipolar hypervectors."""
        self._check_fitted()
        if self.modalities != "both":
            # With one modality zeroed, every segment reduces to that modality's hypervector.
            return sign(image_part + text_part)
        text_end, image_end, bundle_end = (int(end) for end in self.layout_)
        return np.concatenate(
            [
                sign(text_part[:, :text_end]),
                sign(image_part[:, text_end:image_end]),
                sign(image_part[:, image_end:bundle_end] + text_part[:, image_end:bundle_end]),
                bind(sign(image_part[:, bundle_end:]), sign(text_part[:, bundle_end:])),
            ],
            1,
        )

    def state(self) -> dict[str, np.ndarray]:
        """Learned arrays, for saving."""
        self._check_fitted()
        return {
            "image_mean": self.image_mean_,
            "image_scale": self.image_scale_,
            "text_mean": self.text_mean_,
            "text_scale": self.text_scale_,
            "image_projection": self.image_projection_,
            "text_projection": self.text_projection_,
            "image_offsets": self.image_offsets_,
            "layout": self.layout_,
        }

    def load_state(self, arrays: dict[str, np.ndarray]) -> BindingEncoder:
        """Restore the arrays returned by :meth:`state`."""
        self.image_mean_ = arrays["image_mean"].astype(np.float32)
        self.image_scale_ = arrays["image_scale"].astype(np.float32)
        self.text_mean_ = arrays["text_mean"].astype(np.float32)
        self.text_scale_ = arrays["text_scale"].astype(np.float32)
        self.image_projection_ = arrays["image_projection"].astype(np.int8)
        self.text_projection_ = arrays["text_projection"].astype(np.int8)
        # A model saved before the offsets existed was projected through zero.
        if "image_offsets" in arrays:
            self.image_offsets_ = arrays["image_offsets"].astype(np.float32)
        elif self.image_offset == 0:
            self.image_offsets_ = np.zeros(self.dim, dtype=np.float32)
        else:
            raise ValueError(f"no image_offsets for image_offset {self.image_offset}")
        if self.image_offsets_.shape != (self.dim,):
            raise ValueError(f"image_offsets has shape {self.image_offsets_.shape}")
        # A model saved before the unimodal segments existed has no layout and is refused here
        # rather than decoded with dimensions that mean something else.
        self.layout_ = arrays["layout"].astype(np.int64)
        if not np.array_equal(self.layout_, self._layout()):
            raise ValueError(
                f"layout {self.layout_.tolist()} does not match dim {self.dim}, binding "
                f"{self.binding} and unimodal_share {self.unimodal_share}"
            )
        self._prepare()
        return self

    def segments(self) -> dict[Segment, tuple[int, int]]:
        """Columns ``(start, end)`` of the instruction alone, the photo alone and the binding."""
        self._check_fitted()
        text_end, image_end = int(self.layout_[0]), int(self.layout_[1])
        return {
            "instruction": (0, text_end),
            "photo": (text_end, image_end),
            "binding": (image_end, self.dim),
        }

    def _layout(self) -> IntArray:
        """Where the segments end: ``[text_end, image_end, bundle_end]`` ``(3,)``.

        Dimensions ``[0, text_end)`` carry the instruction alone, ``[text_end, image_end)`` the
        photo alone, ``[image_end, bundle_end)`` the bundle and ``[bundle_end, D)`` the Hadamard
        binding; ``both`` splits the binding's dimensions in half.
        """
        unimodal = round(self.unimodal_share * self.dim)
        text_end = unimodal // 2
        bound = self.dim - unimodal
        bundle = {"bundle": bound, "hadamard": 0, "both": bound // 2}[self.binding]
        return np.array([text_end, unimodal, unimodal + bundle], dtype=np.int64)

    def _prepare(self) -> None:
        # Kept transposed in float32 so that projection is one BLAS call.
        self._image_matrix = np.ascontiguousarray(self.image_projection_.T, dtype=np.float32)
        self._text_matrix = np.ascontiguousarray(self.text_projection_.T, dtype=np.float32)

    def _check_fitted(self) -> None:
        if not hasattr(self, "image_projection_"):
            raise NotFittedError("the binding encoder is not fitted; call fit() first")


def _standardisation(embeddings: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Per-feature mean and scale, the scale also divided by ``sqrt(d)``.

    The extra ``1/sqrt(d)`` gives each modality's projection unit variance per dimension, so
    that neither modality drowns the other in a bundle whatever its embedding length.
    """
    mean = embeddings.mean(axis=0).astype(np.float32)
    std = embeddings.std(axis=0).astype(np.float32)
    # Constant features carry nothing; a unit std keeps them at zero after centring.
    std = np.where(std > 1e-6, std, np.float32(1.0))
    scale = (1.0 / (std * np.sqrt(embeddings.shape[1]))).astype(np.float32)
    return mean, scale
