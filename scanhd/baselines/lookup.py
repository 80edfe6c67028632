"""The paper's rule-based baseline: look the instruction up in a table built from training.

It memorises which configuration each (normalised) instruction came with, so it is strong
wherever test instructions repeat training ones and blind to the photo.
"""

from __future__ import annotations

import re
from collections import defaultdict

import numpy as np

from scanhd.arrays import IntArray
from scanhd.baselines.base import Features, check_fitted, check_targets

_PUNCTUATION = re.compile(r"[^\w\s]")
_WHITESPACE = re.compile(r"\s+")


def normalise_instruction(text: str) -> str:
    """Lowercase, punctuation replaced by spaces, runs of whitespace collapsed, ends stripped.

    Punctuation becomes a space rather than vanishing so that ``close-up`` and ``close up`` meet.
    """
    return _WHITESPACE.sub(" ", _PUNCTUATION.sub(" ", text.lower())).strip()


def column_modes(targets: IntArray) -> IntArray:
    """The most frequent level per column, ``(m, P)`` -> ``(P,)``; ties go to the lower level."""
    return np.array([np.bincount(column).argmax() for column in targets.T], dtype=np.int64)


class RuleLookup:
    """Normalised instruction -> per-parameter modal levels seen with it in training.

    An instruction not seen in training gets the per-parameter mode of the whole training split.
    """

    name = "rule_lookup"

    def fit(self, features: Features, targets: IntArray) -> RuleLookup:
        """Build the table from ``n`` instructions and their level indices ``(n, P)``."""
        targets = check_targets(targets, len(features))
        rows: defaultdict[str, list[int]] = defaultdict(list)
        for row, instruction in enumerate(features.instructions):
            rows[normalise_instruction(instruction)].append(row)
        self.fallback_ = column_modes(targets)
        self.table_ = {key: column_modes(targets[indices]) for key, indices in rows.items()}
        return self

    def predict(self, features: Features) -> IntArray:
        """Level indices ``(n, P)``: the table's entry, or the global modes when unseen."""
        check_fitted(self, "table_", self.name)
        found = [
            self.table_.get(normalise_instruction(instruction), self.fallback_)
            for instruction in features.instructions
        ]
        return np.array(found, dtype=np.int64).reshape(len(found), self.fallback_.shape[0])
