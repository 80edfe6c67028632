"""A peer hyperdimensional classifier built from the ``torch-hd`` package.

It runs torchhd's OnlineHD recipe: a :class:`torchhd.embeddings.Sinusoid` encoder (non-linear
random projection, ``cos(x W^T + b) * sin(x W^T)``) into ``D`` dimensions and a
:class:`torchhd.models.Centroid` per parameter trained with ``Centroid.add_online``. Unlike
``torchhd.classifiers.OnlineHD``, which owns its encoder and re-encodes every batch of every
epoch, the hypervectors are encoded once per fit and shared by the P memories.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import torch
from torchhd.embeddings import Sinusoid
from torchhd.models import Centroid

from scanhd.arrays import FloatArray, IntArray
from scanhd.baselines.base import Heads, level_widths
from scanhd.baselines.embedding import EmbeddingClassifier
from scanhd.baselines.torch_scope import torch_fit_scope

_ENCODE_ROWS = 1024
"""Rows encoded at a time, bounding the ``(rows, D)`` intermediates of the sinusoid."""


class OnlineHDHeads:
    """A shared Sinusoid encoder and one OnlineHD centroid memory per parameter.

    Args:
        dim: hypervector dimensionality ``D``.
        epochs: passes of ``add_online`` over the training rows.
        batch_size: rows per ``add_online`` call.
        seed: seed of the projection, its phases and the batch order.
    """

    def __init__(self, dim: int, epochs: int, batch_size: int, seed: int) -> None:
        self.dim = dim
        self.epochs = epochs
        self.batch_size = batch_size
        self.seed = seed

    def fit(self, inputs: FloatArray, targets: IntArray) -> OnlineHDHeads:
        """``(n, d)`` standardised inputs, ``(n, P)`` level indices -> self."""
        y = torch.from_numpy(targets)
        with torch_fit_scope(self.seed):
            self.encoder_ = Sinusoid(inputs.shape[1], self.dim)
            hypervectors = self._encode(inputs)
            self.memories_ = [Centroid(self.dim, width) for width in level_widths(targets)]
            with _zero_prototypes_expected():
                for _ in range(self.epochs):
                    for batch in torch.split(torch.randperm(len(y)), self.batch_size):
                        for k, memory in enumerate(self.memories_):
                            # lr stays at 1: from zero prototypes every update scales with lr,
                            # and cosine similarity ignores scale, so lr cannot change a result.
                            memory.add_online(hypervectors[batch], y[batch, k])
        return self

    def scores(self, inputs: FloatArray) -> list[FloatArray]:
        """Per parameter, ``(n, k_p)`` cosine similarities to the level prototypes."""
        hypervectors = self._encode(inputs)
        with torch.inference_mode(), _zero_prototypes_expected():
            return [memory(hypervectors).numpy().astype(np.float32) for memory in self.memories_]

    def _encode(self, inputs: FloatArray) -> torch.Tensor:
        rows = torch.from_numpy(np.ascontiguousarray(inputs, dtype=np.float32))
        with torch.no_grad():
            return torch.cat([self.encoder_(chunk) for chunk in torch.split(rows, _ENCODE_ROWS)])


@contextmanager
def _zero_prototypes_expected() -> Iterator[None]:
    """Silence torchhd's warning about similarities to zero vectors, which are expected here.

    Prototypes start at zero, as in torchhd's OnlineHD, and a level absent from the training
    split keeps a zero prototype (similarity 0 to everything); torchhd warns on every such call.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="The norm of a vector is nearly zero")
        yield


class TorchHDPeer(EmbeddingClassifier):
    """torchhd's OnlineHD on the concatenated standardised photo and instruction embeddings.

    Args:
        dim: hypervector dimensionality ``D``.
        epochs: passes over the training rows.
        batch_size: rows per online update.
        seed: seed of the encoder and the batch order.
    """

    name = "torchhd"
    modality = "both"

    def __init__(
        self, dim: int = 10_000, epochs: int = 20, batch_size: int = 64, seed: int = 0
    ) -> None:
        self.dim = dim
        self.epochs = epochs
        self.batch_size = batch_size
        self.seed = seed

    def new_heads(self) -> Heads:
        return OnlineHDHeads(self.dim, self.epochs, self.batch_size, self.seed)
