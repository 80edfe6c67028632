"""The flywheel's commands: ``import``, ``retrain`` and ``export`` (the distilled dataset D*)."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from app.cli.service import CommandError, command_settings, database_sessions
from app.photo_storage import build_photo_store
from flywheel.importing import import_dataset
from flywheel.knowledge import OBJECTS_BY_ID
from flywheel.retraining import Retrainer
from flywheel.review.store_checks import StoreChecker
from flywheel.store import samples
from flywheel.store.models import Sample
from flywheel.store.photos import EXTENSIONS
from flywheel.store.vocabulary import Provenance, RetrainKind
from scanhd.dataset import MANIFEST, SLOT_FIELDS, read_dataset
from scanhd.encoders import build_encoder
from scanhd.encoders.cache import EmbeddingCache

UNKNOWN = "unknown"
"""Written for manifest fields a sample does not know (feedback photos name no object)."""


def add_flywheel_commands(commands: Any) -> None:
    retrain = commands.add_parser("retrain", help="retrain the active model now")
    retrain.add_argument(
        "--full", action="store_true", help="a fresh fit on every canonical sample"
    )
    retrain.set_defaults(handler=_retrain)
    importing = commands.add_parser(
        "import", help="add a data directory to the store; failing samples go to review"
    )
    importing.add_argument("--data", required=True, type=Path, help="data directory")
    importing.add_argument(
        "--provenance",
        choices=[Provenance.IMPORT.value, Provenance.WORLD.value],
        default=Provenance.IMPORT.value,
        help="where it comes from",
    )
    importing.add_argument("--quiet", action="store_true", help="no progress bars")
    importing.set_defaults(handler=_import)
    export = commands.add_parser("export", help="write the canonical samples as a data directory")
    export.add_argument("--out", required=True, type=Path, help="directory to create")
    export.set_defaults(handler=_export)


def _retrain(arguments: argparse.Namespace) -> None:
    settings = command_settings()
    encoder = build_encoder(
        settings.encoder, clip_model=settings.clip_model, clip_checkpoint=settings.clip_checkpoint
    )
    with database_sessions() as sessions:
        retrainer = Retrainer(
            sessions,
            encoder,
            settings.sensor_profile(),
            build_photo_store(settings, sessions.kw["bind"]),
            settings.retrain_policy(),
            cache=EmbeddingCache(settings.embeddings_dir(), encoder),
        )
        job = retrainer.run(
            RetrainKind.FULL if arguments.full else RetrainKind.INCREMENTAL, "command line"
        )
    print(json.dumps({"job": job.id, "status": job.status, **job.report}, indent=2))


def _export(arguments: argparse.Namespace) -> None:
    out: Path = arguments.out
    if out.exists() and any(out.iterdir()):
        raise CommandError(f"{out} exists and is not empty; choose a new directory")
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".export-", dir=out.parent))
    try:
        count = _write_export(staging)
        if out.exists():
            out.rmdir()
        os.replace(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    print(f"wrote {count} canonical samples to {out / MANIFEST}")


def _write_export(root: Path) -> int:
    (root / "images").mkdir()
    lines = []
    with database_sessions() as sessions, sessions() as session:
        photos = build_photo_store(command_settings(), sessions.kw["bind"])
        for sample, media_type in samples.canonical_with_media_types(session):
            image = f"images/{sample.photo_sha256}.{EXTENSIONS[media_type]}"
            if not (root / image).exists():
                data, _ = photos.read(session, sample.photo_sha256, sample_id=sample.id)
                (root / image).write_bytes(data)
            lines.append(json.dumps(_manifest_line(sample, image)))
    (root / MANIFEST).write_text("".join(line + "\n" for line in lines), encoding="utf-8")
    return len(lines)


def _manifest_line(sample: Sample, image: str) -> dict[str, Any]:
    attributes = sample.attributes or {}
    known = OBJECTS_BY_ID.get(sample.object_id or "")
    return {
        "id": sample.id,
        "image": image,
        "instruction": sample.instruction,
        "parameters": sample.parameters,
        "slots": sample.slots or dict.fromkeys(SLOT_FIELDS, UNKNOWN),
        "object": sample.object_id or UNKNOWN,
        "category": attributes.get("category") or (known.category.value if known else UNKNOWN),
        "surface": attributes.get("surface") or (known.default_surface.value if known else UNKNOWN),
        "position": attributes.get("position", UNKNOWN),
        "rotation": attributes.get("rotation", UNKNOWN),
        "lighting": attributes.get("lighting", UNKNOWN),
        "key": sample.key or f"sample-{sample.id}",
        **({"size": attributes["size"]} if attributes.get("size") else {}),
    }


def _import(arguments: argparse.Namespace) -> None:
    settings = command_settings()
    profile = settings.sensor_profile()
    dataset = read_dataset(arguments.data, profile)
    encoder = build_encoder(
        settings.encoder, clip_model=settings.clip_model, clip_checkpoint=settings.clip_checkpoint
    )
    cache = EmbeddingCache(settings.embeddings_dir(), encoder)
    images = cache.embed_images([sample.image for sample in dataset], progress=not arguments.quiet)
    with database_sessions() as sessions:
        photos = build_photo_store(settings, sessions.kw["bind"])
        checker = StoreChecker(sessions, encoder, profile, photos)
        summary = import_dataset(
            sessions,
            photos,
            dataset,
            images,
            provenance=Provenance(arguments.provenance),
            actor="command line",
            check=checker.check_batch,
            progress=not arguments.quiet,
        )
    print(
        f"imported {summary.samples} samples from {arguments.data}: {summary.canonical} "
        f"canonical, {summary.needs_review} queued for review, {summary.holdout} held out"
    )
