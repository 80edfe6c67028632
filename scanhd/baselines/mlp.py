"""A small multi-output MLP: one shared hidden layer, one softmax head per parameter.

Sharing the hidden layer makes one network serve all P parameters (scikit-learn's MLPClassifier
cannot do multi-class multi-output, and P separate networks would cost P times the training).
"""

from __future__ import annotations

import copy
import itertools

import numpy as np
import torch
from torch import nn
from torch.nn import functional

from scanhd.arrays import FloatArray, IntArray
from scanhd.baselines.base import level_widths
from scanhd.baselines.torch_scope import torch_fit_scope


class MLPHeads:
    """``d -> hidden (ReLU) -> sum(k_p)`` logits, trained with Adam and early stopping.

    The loss is the sum over parameters of each head's cross-entropy. A ``validation_fraction``
    of the training rows is held out; training stops once its loss has not improved for
    ``patience`` epochs, and the weights of the best epoch are kept.

    Args:
        hidden: width of the hidden layer.
        max_epochs: upper bound on passes over the training rows.
        batch_size: rows per Adam step.
        learning_rate: Adam step size.
        weight_decay: L2 penalty (Adam's coupled form).
        validation_fraction: share of the rows held out for early stopping.
        patience: epochs without validation improvement before stopping.
        seed: seed of the initial weights, the validation split and the batch order.
    """

    def __init__(
        self,
        hidden: int = 256,
        max_epochs: int = 200,
        batch_size: int = 128,
        learning_rate: float = 1e-3,
        weight_decay: float = 1e-4,
        validation_fraction: float = 0.1,
        patience: int = 10,
        seed: int = 0,
    ) -> None:
        self.hidden = hidden
        self.max_epochs = max_epochs
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.weight_decay = weight_decay
        self.validation_fraction = validation_fraction
        self.patience = patience
        self.seed = seed

    def fit(self, inputs: FloatArray, targets: IntArray) -> MLPHeads:
        """``(n, d)`` standardised inputs, ``(n, P)`` level indices -> self."""
        widths = level_widths(targets)
        bounds = np.cumsum([0, *widths])
        self.parts_ = [slice(int(a), int(b)) for a, b in itertools.pairwise(bounds)]
        x = torch.from_numpy(np.ascontiguousarray(inputs, dtype=np.float32))
        y = torch.from_numpy(targets)
        with torch_fit_scope(self.seed):
            network = nn.Sequential(
                nn.Linear(x.shape[1], self.hidden), nn.ReLU(), nn.Linear(self.hidden, sum(widths))
            )
            order = torch.randperm(x.shape[0])
            n_held = max(1, round(self.validation_fraction * x.shape[0]))
            held, kept = order[:n_held], order[n_held:]
            self.network_ = self._train(network, x[kept], y[kept], x[held], y[held])
        return self

    def scores(self, inputs: FloatArray) -> list[FloatArray]:
        """Per parameter, ``(n, k_p)`` softmax probabilities."""
        with torch.inference_mode():
            logits = self.network_(torch.from_numpy(np.ascontiguousarray(inputs, np.float32)))
            return [functional.softmax(logits[:, part], dim=1).numpy() for part in self.parts_]

    def _train(
        self,
        network: nn.Sequential,
        x: torch.Tensor,
        y: torch.Tensor,
        x_held: torch.Tensor,
        y_held: torch.Tensor,
    ) -> nn.Sequential:
        optimiser = torch.optim.Adam(
            network.parameters(), lr=self.learning_rate, weight_decay=self.weight_decay
        )
        best_loss, best_state, stale = float("inf"), copy.deepcopy(network.state_dict()), 0
        for _ in range(self.max_epochs):
            for batch in torch.split(torch.randperm(x.shape[0]), self.batch_size):
                optimiser.zero_grad()
                torch.autograd.backward(self._loss(network(x[batch]), y[batch]))
                optimiser.step()
            with torch.no_grad():
                held_loss = float(self._loss(network(x_held), y_held))
            # A tolerance keeps float noise from counting as progress.
            if held_loss < best_loss - 1e-4:
                best_loss, best_state, stale = held_loss, copy.deepcopy(network.state_dict()), 0
            else:
                stale += 1
                if stale >= self.patience:
                    break
        network.load_state_dict(best_state)
        return network

    def _loss(self, logits: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        return sum(
            (
                functional.cross_entropy(logits[:, part], y[:, k])
                for k, part in enumerate(self.parts_)
            ),
            start=torch.zeros(()),
        )
