"""``scanhd photos migrate --to database|directory``: move the photo bytes between stores."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from app.cli.service import CommandError, command_settings, database_sessions
from app.photo_storage import PhotoBackend, photo_backend, photo_store_of
from flywheel.store.photo_migration import migrate_photos

BACKENDS: tuple[PhotoBackend, ...] = ("database", "directory")


def add_photos_commands(commands: Any) -> None:
    photos = commands.add_parser("photos", help="the photo store")
    actions = photos.add_subparsers(required=True, metavar="ACTION")
    migrate = actions.add_parser(
        "migrate",
        help="move every photo into the other store (checked by sha256; run again if stopped)",
    )
    migrate.add_argument("--to", required=True, choices=BACKENDS, help="the store to move into")
    migrate.add_argument(
        "--keep-source", action="store_true", help="leave the photos in the old store too"
    )
    migrate.add_argument("--quiet", action="store_true", help="no progress bar")
    migrate.set_defaults(handler=_migrate)


def _migrate(arguments: argparse.Namespace) -> None:
    settings = command_settings()
    target_backend: PhotoBackend = arguments.to
    source_backend = next(backend for backend in BACKENDS if backend != target_backend)
    with database_sessions() as sessions:
        summary = migrate_photos(
            sessions,
            photo_store_of(source_backend, settings),
            photo_store_of(target_backend, settings),
            keep_source=arguments.keep_source,
            progress=not arguments.quiet,
        )
        serving_from = photo_backend(settings, sessions.kw["bind"])
    print(
        f"{summary.photos} photos: {summary.copied} copied to the {target_backend} store, "
        f"{summary.already_there} there already, {summary.removed} removed from the "
        f"{source_backend} store"
    )
    if serving_from != target_backend:
        print(
            f"the service reads the {serving_from} store: set SCANHD_PHOTO_STORE={target_backend}",
            file=sys.stderr,
        )
    if summary.missing:
        raise CommandError(
            f"{len(summary.missing)} photos are in neither store (their bytes were lost before "
            f"this migration), e.g. {summary.missing[0]}"
        )
