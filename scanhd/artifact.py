"""Versioned model artifacts: arrays plus a JSON manifest in one zip file, no pickle.

The file is a zip holding ``manifest.json`` and one ``.npy`` member per learned array (so
``numpy.load`` reads it as an npz). The manifest records the sensor profile, the encoder's
fingerprint, dimensions, seed, binding, a hash of the training data, metrics and a checksum of
every array, so that a corrupt file or a mismatched encoder is refused on load.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
import zipfile
from dataclasses import dataclass, fields
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from scanhd.errors import ArtifactError, EncoderMismatchError
from scanhd.hyperparameters import Hyperparameters
from scanhd.profile import SensorProfile, load_profile
from scanhd.recommender import ScanHDRecommender

FORMAT = "scanhd-model"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class ModelArtifact:
    """A trained recommender with the manifest that describes it."""

    recommender: ScanHDRecommender
    manifest: dict[str, Any]

    @property
    def version(self) -> str:
        return str(self.manifest["version"])

    @property
    def encoder_fingerprint(self) -> str:
        return str(self.manifest["encoder"]["fingerprint"])


def build_manifest(
    recommender: ScanHDRecommender,
    *,
    encoder_name: str,
    encoder_fingerprint: str,
    image_dim: int,
    text_dim: int,
    data_hash: str,
    samples: int,
    metrics: dict[str, Any],
    parent: str | None = None,
) -> dict[str, Any]:
    """Describe a trained recommender; the version is derived from time and content."""
    arrays = recommender.state()
    checksums = {name: _checksum(array) for name, array in arrays.items()}
    content = hashlib.sha256(json.dumps(checksums, sort_keys=True).encode()).hexdigest()
    created = datetime.now(UTC)
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "version": f"{created:%Y%m%d-%H%M%S}-{content[:8]}",
        "created": created.isoformat(),
        "parent": parent,
        "profile": recommender.profile.fingerprint(),
        "encoder": {"name": encoder_name, "fingerprint": encoder_fingerprint},
        "dimensions": {
            "image": image_dim,
            "text": text_dim,
            "hypervector": recommender.hyperparameters.dim,
        },
        "hyperparameters": recommender.hyperparameters.to_json(),
        "training": {"data_hash": data_hash, "samples": samples},
        "metrics": metrics,
        "arrays": checksums,
    }


def to_bytes(recommender: ScanHDRecommender, manifest: dict[str, Any]) -> bytes:
    """Serialise to the artifact file format."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_STORED) as archive:
        archive.writestr("manifest.json", json.dumps(manifest, indent=2, sort_keys=True))
        for name, array in recommender.state().items():
            member = io.BytesIO()
            np.save(member, array, allow_pickle=False)
            archive.writestr(f"{name}.npy", member.getvalue())
    return buffer.getvalue()


def save(path: str | Path, recommender: ScanHDRecommender, manifest: dict[str, Any]) -> Path:
    """Write the artifact atomically (temporary file, then rename) and return its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = to_bytes(recommender, manifest)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


def load(
    source: str | Path | bytes,
    *,
    encoder_fingerprint: str | None = None,
    profile: SensorProfile | None = None,
) -> ModelArtifact:
    """Read an artifact from a path or bytes and check it fully.

    Refuses (with :class:`ArtifactError`) a file that is not an artifact, is truncated, or whose
    arrays do not match their checksums; refuses with :class:`EncoderMismatchError` a model made
    by an encoder other than ``encoder_fingerprint`` when that is given; and a profile other than
    ``profile`` when that is given.
    """
    name = "<bytes>" if isinstance(source, bytes) else str(source)
    try:
        data = source if isinstance(source, bytes) else Path(source).read_bytes()
    except OSError as exc:
        raise ArtifactError(f"{name}: cannot be read ({exc.strerror})") from exc
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            manifest = json.loads(archive.read("manifest.json"))
            arrays = {
                member.removesuffix(".npy"): np.load(
                    io.BytesIO(archive.read(member)), allow_pickle=False
                )
                for member in archive.namelist()
                if member.endswith(".npy")
            }
    except (zipfile.BadZipFile, KeyError, ValueError, OSError, EOFError) as exc:
        raise ArtifactError(f"{name}: not a readable model artifact ({exc})") from exc
    _check_manifest(name, manifest, arrays)
    if encoder_fingerprint is not None:
        ensure_encoder(manifest, encoder_fingerprint, name)
    if profile is None:
        profile = load_profile(manifest["profile"]["name"])
    if profile.fingerprint() != manifest["profile"]:
        raise ArtifactError(
            f"{name}: model {manifest['version']} was trained for profile "
            f"{manifest['profile']['name']} with other levels than profile {profile.name}"
        )
    recommender = ScanHDRecommender(profile, _saved_hyperparameters(name, manifest))
    try:
        recommender.load_state(arrays)
    except (KeyError, ValueError) as exc:
        raise ArtifactError(f"{name}: arrays do not fit the manifest ({exc})") from exc
    return ModelArtifact(recommender, manifest)


def _saved_hyperparameters(name: str, manifest: dict[str, Any]) -> Hyperparameters:
    """The hyperparameters a manifest records, as the model was trained with them.

    A model saved before the photo offsets existed projected through zero, one saved before
    the joint decoding decoded each parameter on its own, and one saved before the readouts
    read every memory from the whole hypervector; one saved before the slots encoding
    projected the embeddings, and one saved before relit photos existed fitted its photo reader
    on the photos only. A learning rate recorded by an older model is left out: it only
    scaled every class hypervector (see :data:`~scanhd.hd.memory.STEP`).
    """
    before = {
        "encoding": "projection",
        "image_offset": 0.0,
        "unknown_penalty": 0.0,
        "relit_views": 0,
    }
    recorded = {**before, "readouts": "whole", **manifest["hyperparameters"]}
    recorded.pop("learning_rate", None)
    unknown = sorted(set(recorded) - {item.name for item in fields(Hyperparameters)})
    if unknown:
        raise ArtifactError(f"{name}: hyperparameters this build does not know: {unknown}")
    try:
        return Hyperparameters(**recorded)
    except ValueError as exc:
        raise ArtifactError(f"{name}: {exc}") from exc


def ensure_encoder(manifest: dict[str, Any], encoder_fingerprint: str, name: str) -> None:
    """Refuse a model made by an encoder other than the one with ``encoder_fingerprint``."""
    if manifest["encoder"]["fingerprint"] != encoder_fingerprint:
        raise EncoderMismatchError(
            f"{name}: model {manifest['version']} was trained with encoder "
            f"{manifest['encoder']['name']} ({manifest['encoder']['fingerprint'][:16]}...), "
            f"not with the configured one ({encoder_fingerprint[:16]}...)"
        )


def _check_manifest(name: str, manifest: Any, arrays: dict[str, np.ndarray]) -> None:
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise ArtifactError(f"{name}: not a {FORMAT} artifact")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise ArtifactError(
            f"{name}: artifact format version {manifest.get('format_version')} is not supported "
            f"(this build reads version {FORMAT_VERSION})"
        )
    expected = manifest.get("arrays", {})
    if set(expected) != set(arrays):
        missing = sorted(set(expected) ^ set(arrays))
        raise ArtifactError(f"{name}: arrays missing or unexpected: {missing}")
    for array_name, array in arrays.items():
        if _checksum(array) != expected[array_name]:
            raise ArtifactError(f"{name}: array {array_name} does not match its checksum")


def _checksum(array: np.ndarray) -> str:
    digest = hashlib.sha256()
    digest.update(f"{array.dtype.str}{array.shape}".encode())
    digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()
