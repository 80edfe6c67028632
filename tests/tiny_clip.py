"""A tiny randomly initialised open_clip model, for exercising the CLIP code path offline.

One transformer layer per tower, width 32, 32x32 photos and a 16-token context: built from a
model-config JSON and saved as a local checkpoint, the way a plant brings its own model.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

EMBED_DIM = 32


def tiny_clip_config(width: int = 32) -> dict[str, object]:
    return {
        "embed_dim": EMBED_DIM,
        "vision_cfg": {
            "image_size": 32,
            "layers": 1,
            "width": width,
            "head_width": 16,
            "patch_size": 16,
        },
        "text_cfg": {
            "context_length": 16,
            "vocab_size": 49408,
            "width": width,
            "heads": 2,
            "layers": 1,
        },
    }


def save_tiny_clip_weights(config_path: Path, target: Path, seed: int) -> Path:
    """Random weights for the architecture in ``config_path``, saved as a state dict."""
    import open_clip

    torch.manual_seed(seed)
    model = open_clip.CLIP(**json.loads(config_path.read_text()))
    if target.suffix == ".safetensors":
        from safetensors.torch import save_file

        save_file(model.state_dict(), str(target))
    else:
        torch.save(model.state_dict(), target)
    return target
