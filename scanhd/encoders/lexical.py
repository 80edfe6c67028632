"""A weight-free lexical hypervector of an instruction: its words and word pairs, hashed.

A sentence embedding pools every word into one vector, so a word that decides an intent slot
("entire", "just", a region's name) moves it little beside the rest of the sentence. Beside it,
the instruction's lower-cased words and adjacent word pairs are each hashed (CRC-32, fixed
across processes and platforms) to one of ``dim`` dimensions with a hashed sign, and the sum
is scaled to unit length: a random-projection code of the bag of words and bigrams, in which
two instructions that share words are similar and a linear reader can pick out one word.

The dimension was chosen on validation keys carved from the training side of the default
world (seeds 0-2): 2,048 dimensions gave 87.2 average and 63.6 all-five Exact, 512 gave
86.1 and 61.5 (the slot readers confuse more words that share a dimension).
"""

from __future__ import annotations

import re
import zlib
from collections.abc import Sequence
from itertools import pairwise

import numpy as np

from scanhd.arrays import FloatArray

DEFAULT_LEXICAL_DIM = 2048
LEXICAL_VERSION = "lex1"
"""Part of an encoder's fingerprint (words and bigrams, CRC-32): another tokenisation or hash
is another embedding."""
_WORD = re.compile(r"[a-z0-9]+")


def lexical_features(texts: Sequence[str], dim: int = DEFAULT_LEXICAL_DIM) -> FloatArray:
    """``(n,)`` texts -> ``(n, dim)`` float32 rows of unit norm (zero for a text with no word)."""
    out = np.zeros((len(texts), dim), dtype=np.float32)
    for row, text in enumerate(texts):
        words = _WORD.findall(text.casefold())
        grams = set(words) | {f"{a} {b}" for a, b in pairwise(words)}
        for gram in grams:
            code = zlib.crc32(gram.encode("utf-8"))
            out[row, code % dim] += 1.0 if code >> 31 else -1.0
        norm = float(np.linalg.norm(out[row]))
        if norm > 0:
            out[row] /= norm
    return out
