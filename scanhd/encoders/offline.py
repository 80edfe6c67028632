"""Keep the Hugging Face stack from reaching the network.

ScanHD runs on plant machines without internet and must never download weights: every model
comes from a local file. The hub libraries read their offline switch from the environment when
they are first imported, so :func:`require_offline` sets it before any model library is
imported and also flips the already-read switch when one was imported earlier.
"""

from __future__ import annotations

import os
import sys
from typing import Any


def require_offline() -> None:
    """Make any later Hugging Face hub request fail fast instead of downloading."""
    os.environ["HF_HUB_OFFLINE"] = "1"
    os.environ["TRANSFORMERS_OFFLINE"] = "1"
    constants: Any = sys.modules.get("huggingface_hub.constants")
    if constants is not None:
        constants.HF_HUB_OFFLINE = True
