"""CLIP photo and instruction embeddings from a local open_clip checkpoint.

This is the encoder of the paper: one vision-language model embeds both modalities into a
shared space. It only ever reads local files: the architecture is an open_clip built-in name
or a model-config JSON file (so a plant can run any architecture), the weights a checkpoint
file (``.pt``, ``.bin`` or ``.safetensors``). Pretrained *tags* such as ``openai`` are refused,
because resolving them means downloading.

The model loads on first use or on :meth:`ClipEncoder.load`, once, under a lock.
"""

from __future__ import annotations

import hashlib
import json
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from scanhd.arrays import FloatArray
from scanhd.encoders.hashing import file_sha256
from scanhd.encoders.offline import require_offline
from scanhd.encoders.threads import FairLock, torch_threads
from scanhd.errors import EncoderUnavailableError

SCHEMAS = ("hf-hub:", "local-dir:")
REQUIRED_CONFIG_KEYS = ("embed_dim", "vision_cfg", "text_cfg")
_REGISTRY_LOCK = threading.Lock()
# Model-config files this process registered with open_clip, by architecture name.
_REGISTERED: dict[str, Path] = {}


class ClipEncoder:
    """:class:`~scanhd.encoders.base.Encoder` named ``clip``.

    Photos and instructions -> ``(n, embed_dim)`` float32 with unit rows.

    Args:
        model_name: an open_clip architecture name (``ViT-B-32``) or the path of an open_clip
            model-config JSON (keys ``embed_dim``, ``vision_cfg``, ``text_cfg``), whose file
            stem then names the architecture.
        checkpoint_path: the local weights file.
        batch_size: photos or instructions per forward pass.
        threads: torch threads while encoding (see :mod:`scanhd.encoders.threads`); ``None``
            keeps the process setting.

    Raises :class:`EncoderUnavailableError` at construction when the checkpoint or the
    configuration does not exist or is malformed, and on first use when the weights do not
    fit the architecture.
    """

    def __init__(
        self,
        model_name: str,
        checkpoint_path: str | Path,
        *,
        batch_size: int = 32,
        threads: int | None = 1,
    ) -> None:
        if model_name.startswith(SCHEMAS):
            raise EncoderUnavailableError(
                f"clip model {model_name!r}: hub and directory schemas are not supported; "
                "give an open_clip architecture name or a model-config JSON file"
            )
        self.checkpoint_path = Path(checkpoint_path)
        if not self.checkpoint_path.is_file():
            raise EncoderUnavailableError(
                f"{self.checkpoint_path}: no such CLIP checkpoint file (checkpoints are never "
                "downloaded; pretrained tags such as 'openai' are not accepted)"
            )
        self.batch_size = batch_size
        self.threads = threads
        self.architecture, self._config = _resolve_config(model_name)
        self._lock = FairLock()
        self._model: Any = None
        self._preprocess: Callable[[Image.Image], Any] | None = None
        self._tokenizer: Callable[[list[str]], Any] | None = None

    @property
    def name(self) -> str:
        return "clip"

    @property
    def image_dim(self) -> int:
        return int(self._config["embed_dim"])

    @property
    def text_dim(self) -> int:
        return int(self._config["embed_dim"])

    @property
    def decode_size(self) -> tuple[int, int]:
        """The vision tower's input side, for both sides: the preprocessing resizes the shorter
        side to it, then crops the centre."""
        size = self._config["vision_cfg"].get("image_size", 224)
        side = int(max(size) if isinstance(size, list | tuple) else size)
        return (side, side)

    def fingerprint(self) -> str:
        """``clip:<architecture>:<config sha256 prefix>:<checkpoint sha256>@<side>``: the size
        photos are decoded to is part of it, since the preprocessing starts from there."""
        config = json.dumps(self._config, sort_keys=True).encode()
        config_digest = hashlib.sha256(config).hexdigest()[:16]
        checkpoint = file_sha256(self.checkpoint_path)
        return f"clip:{self.architecture}:{config_digest}:{checkpoint}@{self.decode_size[0]}"

    def load(self) -> None:
        """Load the model now instead of on first use; idempotent and thread-safe."""
        with self._lock:
            self._load_locked()

    def encode_images(self, images: Sequence[Image.Image]) -> FloatArray:
        """``(n,)`` photos -> ``(n, embed_dim)`` float32 with unit rows."""
        return self._encode(
            images, lambda model, batch: model.encode_image(batch, normalize=True), self._pixels
        )

    def encode_texts(self, texts: Sequence[str]) -> FloatArray:
        """``(n,)`` instructions -> ``(n, embed_dim)`` float32 with unit rows."""
        return self._encode(
            texts, lambda model, batch: model.encode_text(batch, normalize=True), self._tokens
        )

    def _pixels(self, images: Sequence[Image.Image]) -> Any:
        import torch

        assert self._preprocess is not None
        return torch.stack([self._preprocess(image.convert("RGB")) for image in images])

    def _tokens(self, texts: Sequence[str]) -> Any:
        assert self._tokenizer is not None
        return self._tokenizer(list(texts))

    def _encode(
        self,
        items: Sequence[Any],
        forward: Callable[[Any, Any], Any],
        prepare: Callable[[Sequence[Any]], Any],
    ) -> FloatArray:
        import torch

        out = np.zeros((len(items), int(self._config["embed_dim"])), dtype=np.float32)
        for start in range(0, len(items), self.batch_size):
            # Taken per batch, so another caller waits for one batch (see threads.FairLock).
            with self._lock, torch.no_grad(), torch_threads(self.threads):
                model = self._load_locked()
                batch = prepare(items[start : start + self.batch_size])
                embeddings = forward(model, batch)
                out[start : start + len(embeddings)] = embeddings.float().numpy()
        return out

    def _load_locked(self) -> Any:
        if self._model is not None:
            return self._model
        require_offline()
        try:
            import open_clip
            from open_clip.transform import PreprocessCfg, image_transform_v2
        except ImportError as exc:
            raise EncoderUnavailableError(
                "the clip encoder needs open-clip-torch, which is not installed; install "
                "scanhd[clip]"
            ) from exc

        # An absolute path can never be mistaken for a pretrained tag, so open_clip only
        # reads the file; default tower weights are off, so nothing else is fetched either.
        checkpoint = str(self.checkpoint_path.resolve())
        try:
            model = open_clip.create_model(
                self.architecture,
                pretrained=checkpoint,
                pretrained_image=False,
                pretrained_text=False,
                device="cpu",
                precision="fp32",
            )
            tokenizer = open_clip.get_tokenizer(self.architecture)
        except Exception as exc:
            # Loaders raise many types (pickle, safetensors, shape mismatches); all of them
            # mean the same thing here: these weights are not usable as this architecture.
            raise EncoderUnavailableError(
                f"{self.checkpoint_path}: cannot be loaded as CLIP {self.architecture} ({exc})"
            ) from exc
        model.eval()
        preprocess_cfg = PreprocessCfg(**open_clip.get_model_preprocess_cfg(model))
        self._preprocess = image_transform_v2(preprocess_cfg, is_train=False)
        self._tokenizer = tokenizer
        self._model = model
        return model


def _resolve_config(model_name: str) -> tuple[str, dict[str, Any]]:
    """``model_name`` -> (open_clip architecture name, model config).

    A JSON path is registered with open_clip under its file stem; a stem that already names
    another architecture is refused rather than silently replacing it.
    """
    require_offline()
    import open_clip

    path = Path(model_name)
    if path.suffix.lower() != ".json":
        config = open_clip.get_model_config(model_name)
        if config is None:
            raise EncoderUnavailableError(
                f"clip model {model_name!r} is not an open_clip architecture; give one of "
                f"open_clip.list_models() or the path of a model-config JSON file"
            )
        return model_name, dict(config)

    config = _read_config(path)
    architecture = path.stem
    with _REGISTRY_LOCK:
        registered = _REGISTERED.get(architecture)
        current = open_clip.get_model_config(architecture)
        if registered is None and current is not None:
            raise EncoderUnavailableError(
                f"{path}: the file name {architecture!r} is already an open_clip architecture; "
                "rename the config file"
            )
        if registered is not None and registered != path.resolve():
            raise EncoderUnavailableError(
                f"{path}: another config file, {registered}, already defines architecture "
                f"{architecture!r} in this process; rename one of them"
            )
        if current != config:
            # First registration, or the file was edited since: open_clip re-reads it.
            open_clip.add_model_config(path.resolve())
            _REGISTERED[architecture] = path.resolve()
    return architecture, config


def _read_config(path: Path) -> dict[str, Any]:
    try:
        config = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise EncoderUnavailableError(f"{path}: no such CLIP model-config file") from exc
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise EncoderUnavailableError(f"{path}: not a readable JSON model config ({exc})") from exc
    if not isinstance(config, dict):
        raise EncoderUnavailableError(f"{path}: not an open_clip model config (not an object)")
    missing = [key for key in REQUIRED_CONFIG_KEYS if key not in config]
    if missing:
        raise EncoderUnavailableError(
            f"{path}: not an open_clip model config (missing {', '.join(missing)})"
        )
    return config
