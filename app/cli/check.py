"""``scanhd check``: the consistency checks over a whole data directory, with a summary.

The data directory, the encoder and the embedding cache come from the service settings
(``SCANHD_DATA_DIR``, ``SCANHD_ENCODER``, ...), so the check sees the embeddings training saw.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from app.cli.service import command_settings
from flywheel.checks import CheckerConfig, check_dataset, format_summary, write_report
from flywheel.synth.world import default_world
from scanhd.encoders import build_encoder
from scanhd.encoders.cache import EmbeddingCache
from scanhd.profile import DEFAULT_PROFILE, load_profile


def add_check_command(commands: Any) -> None:
    check = commands.add_parser("check", help="consistency checks over a data directory")
    check.add_argument("--data", type=Path, help="data directory (default: the default world)")
    check.add_argument("--out", type=Path, help="write the per-sample results here (JSON)")
    check.add_argument("--profile", default=DEFAULT_PROFILE, help="profile name or JSON file")
    check.add_argument(
        "--folds", type=int, default=CheckerConfig().folds, help="k of the k-fold by key"
    )
    check.add_argument("--quiet", action="store_true", help="no progress bars")
    check.set_defaults(handler=_check)


def _check(arguments: argparse.Namespace) -> None:
    settings = command_settings()
    profile = load_profile(arguments.profile)
    data = arguments.data or default_world(settings.data_dir)
    encoder = build_encoder(
        settings.encoder,
        clip_model=settings.clip_model,
        clip_checkpoint=settings.clip_checkpoint,
    )
    cache = EmbeddingCache(settings.embeddings_dir(), encoder)
    config = CheckerConfig(folds=arguments.folds)
    result = check_dataset(data, profile, cache, config, progress=not arguments.quiet)
    failed = sum(not report.passed for report in result.reports)
    print(
        f"{data}: {len(result.reports)} samples, {failed} failing a check ({result.seconds:.1f} s)"
    )
    print(format_summary(result.summaries))
    if arguments.out is not None:
        write_report(arguments.out, result)
        print(f"per-sample results: {arguments.out}")
