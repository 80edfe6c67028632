"""``scanhd labelstudio export|import``: the review queue in and out of Label Studio."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from app.cli.service import CommandError, _session, command_settings, database_sessions
from app.photo_storage import build_photo_store
from flywheel.labelstudio.annotations import import_annotations, plan_import
from flywheel.labelstudio.config import labelling_config
from flywheel.labelstudio.tasks import PhotoLinks, export_tasks
from flywheel.review.store_checks import StoreChecker
from flywheel.store.database import transaction
from flywheel.store.photo_links import PhotoSigner
from flywheel.store.photos import _write_atomically
from scanhd.encoders import build_encoder

DEFAULT_EXPORT_LIMIT = 1000


def add_labelstudio_commands(commands: Any) -> None:
    labelstudio = commands.add_parser("labelstudio", help="review queue items in Label Studio")
    actions = labelstudio.add_subparsers(required=True, metavar="ACTION")
    export = actions.add_parser("export", help="write queue items as Label Studio tasks")
    export.add_argument("--out", required=True, type=Path, help="tasks JSON file to write")
    export.add_argument("--config", type=Path, help="also write the labelling config (XML) here")
    export.add_argument(
        "--limit", type=int, default=DEFAULT_EXPORT_LIMIT, help="at most this many items"
    )
    export.add_argument(
        "--photos-url-prefix", help="the service's base URL for photo links (default: HOST:PORT)"
    )
    export.add_argument(
        "--embed-photos", action="store_true", help="put photos in the tasks as data: URIs"
    )
    export.set_defaults(handler=_export)
    importing = actions.add_parser("import", help="apply a Label Studio JSON export as verdicts")
    importing.add_argument("annotations", type=Path, help="Label Studio JSON export")
    importing.add_argument(
        "--reviewer", help="record verdicts as this reviewer (default: labelstudio:<annotator>)"
    )
    importing.set_defaults(handler=_import)


def _export(arguments: argparse.Namespace) -> None:
    if arguments.limit < 1:
        raise CommandError("--limit must be at least 1")
    settings = command_settings()
    profile = settings.sensor_profile()
    with _session() as session:
        photos = PhotoLinks(
            build_photo_store(settings, session.get_bind().engine),
            arguments.photos_url_prefix or f"http://{settings.host}:{settings.port}",
            PhotoSigner.for_service(session, settings.photo_url_key()),
            settings.photo_url_lifetime(),
            embed=arguments.embed_photos,
        )
        export = export_tasks(session, profile, photos, limit=arguments.limit)
    if arguments.config is not None:
        _write_atomically(arguments.config, labelling_config(profile).encode())
        print(f"wrote {arguments.config}")
    _write_atomically(arguments.out, json.dumps(export.tasks, indent=2).encode() + b"\n")
    print(
        f"wrote {arguments.out}: {len(export.tasks)} of {export.queued} queue items"
        f" (export {export.export_id})"
    )


def _import(arguments: argparse.Namespace) -> None:
    try:
        text = arguments.annotations.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CommandError(f"{arguments.annotations}: cannot be read ({exc})") from exc
    settings = command_settings()
    profile = settings.sensor_profile()
    with database_sessions() as sessions:
        with sessions() as session:  # the whole file checked first: a bad one waits for nothing
            plan = plan_import(session, text, profile=profile, reviewer=arguments.reviewer)
        encoder = build_encoder(
            settings.encoder,
            clip_model=settings.clip_model,
            clip_checkpoint=settings.clip_checkpoint,
        )
        photos = build_photo_store(settings, sessions.kw["bind"])
        checker = StoreChecker(sessions, encoder, profile, photos)
        if plan.revisions:  # only revisions are checked, against the canonical samples
            checker.update_reference()  # the worker's, or one fitted and stored now
        with transaction(sessions) as session:  # read again: the store may have moved since
            summary = import_annotations(
                session,
                text,
                profile=profile,
                check_sample=checker.check_sample,
                round_limit=settings.review_round_limit,
                lease=settings.review_lease(),
                reviewer=arguments.reviewer,
            )
    counts = ", ".join(f"{summary.decisions[name]} {name}" for name in sorted(summary.decisions))
    print(
        f"imported {summary.decisions.total()} verdicts from {arguments.annotations}"
        + (f" ({counts})" if counts else "")
        + f"; {summary.requeued} revisions back in the queue"
        + f"; {summary.skipped} tasks without an annotation skipped"
    )
