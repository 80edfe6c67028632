"""The ``scanhd`` command line: generate the default world, train, recommend.

Domain errors become one line on stderr and exit status 1; usage errors exit with status 2; a
reader of the output that goes away (``| head -1``) ends the command with status 141, without a
traceback.
Outputs are written to a temporary path and renamed, so a failed run leaves nothing behind.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, fields, replace
from pathlib import Path
from typing import Literal, get_args, get_origin, get_type_hints

from PIL import Image

from app.cli.check import add_check_command
from app.cli.flywheel import add_flywheel_commands
from app.cli.labelstudio import add_labelstudio_commands
from app.cli.photos import add_photos_commands
from app.cli.service import add_service_commands
from flywheel.models import train_model
from flywheel.synth.world import default_world, generate_world
from scanhd import artifact
from scanhd.dataset import parse_record, read_dataset
from scanhd.encoders import build_encoder
from scanhd.encoders.base import Encoder
from scanhd.encoders.cache import EmbeddingCache
from scanhd.errors import DatasetError, MissingExtraError, ScanHDError
from scanhd.images import read_image
from scanhd.profile import DEFAULT_PROFILE, load_profile
from scanhd.training import TrainingConfig, annotate_dataset, embed_dataset
from scanhd.validation import check_instruction

DEFAULT_DATA_DIR = "var"
EXIT_BROKEN_PIPE = 128 + signal.SIGPIPE
"""What a shell reports for a program ended by SIGPIPE, the status of ``yes | head -1``'s
``yes``; Python ignores SIGPIPE and raises BrokenPipeError instead."""
EVAL_EXTRA_MODULES = frozenset({"matplotlib", "torchhd"})
"""What the eval extra installs for ``evaluate`` (the report's figures, the HDC peer baseline)."""
QUICK_TRAINING = TrainingConfig(dim=2048, epochs=5)
QUICK_FRACTIONS = (0.5, 1.0)
"""``evaluate --quick``: a small D and a short learning curve."""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``scanhd`` console script."""
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
    parser = _parser()
    arguments = parser.parse_args(argv)
    if arguments.handler is _recommend:
        if arguments.image is not None and arguments.instruction is None:
            parser.error("recommend: --image needs --instruction")
        if arguments.batch is not None and arguments.instruction is not None:
            parser.error("recommend: --instruction goes with --image, not with --batch")
    if arguments.handler is _train:
        try:
            arguments.config = TrainingConfig(
                **{item.name: getattr(arguments, item.name) for item in fields(TrainingConfig)}
            )
        except ValueError as error:
            parser.error(f"train: {error}")
    try:
        arguments.handler(arguments)
        sys.stdout.flush()  # a reader that went away shows here, not at exit
    except ScanHDError as error:
        print(f"scanhd: error: {error}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        # What the command did stays done (commands commit before they print); the rest of the
        # output goes nowhere, so that the flush at exit does not fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="scanhd", description="Scanner parameters from a pre-scan photo and an instruction."
    )
    commands = parser.add_subparsers(required=True, metavar="COMMAND")

    synth = commands.add_parser("synth", help="generate the default world as a data directory")
    synth.add_argument("--out", required=True, type=Path, help="directory to create")
    synth.add_argument("--seed", type=int, default=0)
    synth.add_argument("--small", action="store_true", help="the small world, for tests")
    synth.add_argument("--overwrite", action="store_true", help="replace an existing directory")
    synth.set_defaults(handler=_synth)

    training = commands.add_parser("train", help="train a model on a data directory")
    training.add_argument("--data", type=Path, help="data directory (default: the default world)")
    training.add_argument("--out", required=True, type=Path, help="model file to write")
    _add_encoder_options(training)
    training.add_argument("--profile", default=DEFAULT_PROFILE, help="profile name or JSON file")
    _add_training_options(training)
    training.add_argument("--quiet", action="store_true", help="no progress bars")
    training.set_defaults(handler=_train)

    evaluation = commands.add_parser("evaluate", help="the paper's protocol, with baselines")
    evaluation.add_argument("--out", required=True, type=Path, help="report directory to write")
    evaluation.add_argument("--data", type=Path, help="data directory (default: the default world)")
    evaluation.add_argument("--seeds", type=int, default=3, help="seeds to average over")
    evaluation.add_argument(
        "--jobs",
        type=int,
        default=os.cpu_count() or 1,
        help="fits run side by side in worker processes (default: one per core)",
    )
    evaluation.add_argument(
        "--quick", action="store_true", help="small world, small D, short curve: for tests"
    )
    evaluation.add_argument("--profile", default=DEFAULT_PROFILE, help="profile name or JSON file")
    _add_encoder_options(evaluation)
    evaluation.add_argument("--quiet", action="store_true", help="no progress bars")
    evaluation.set_defaults(handler=_evaluate)

    recommend = commands.add_parser("recommend", help="recommend parameters with a model")
    recommend.add_argument("--model", required=True, type=Path)
    target = recommend.add_mutually_exclusive_group(required=True)
    target.add_argument("--image", type=Path, help="the pre-scan photo")
    target.add_argument(
        "--batch", type=Path, help='JSON lines {"image": PATH, "instruction": TEXT}'
    )
    recommend.add_argument("--instruction", help="the inspection instruction (with --image)")
    recommend.add_argument("--output", type=Path, help="write the JSON lines here (with --batch)")
    _add_encoder_options(recommend, with_name=False)
    recommend.set_defaults(handler=_recommend)
    add_service_commands(commands)
    add_check_command(commands)
    add_flywheel_commands(commands)
    add_labelstudio_commands(commands)
    add_photos_commands(commands)
    return parser


def _add_training_options(parser: argparse.ArgumentParser) -> None:
    """One option per field of the training configuration, named, typed and explained by it."""
    types = get_type_hints(TrainingConfig)
    for item in fields(TrainingConfig):
        kind = types[item.name]
        choices = get_args(kind) if get_origin(kind) is Literal else None
        parser.add_argument(
            f"--{item.name.replace('_', '-')}",
            type=str if choices else kind,
            choices=choices,
            default=item.default,
            help=f"{item.metadata['help']} (default: %(default)s)",
        )


def _add_encoder_options(parser: argparse.ArgumentParser, *, with_name: bool = True) -> None:
    if with_name:
        parser.add_argument("--encoder", choices=("lite", "clip"), default="lite")
    parser.add_argument("--clip-model", help="open_clip model name (clip encoder)")
    parser.add_argument("--clip-checkpoint", type=Path, help="local open_clip checkpoint file")
    parser.add_argument(
        "--data-dir",
        type=Path,
        default=Path(os.environ.get("SCANHD_DATA_DIR", DEFAULT_DATA_DIR)),
        help="where the embedding cache and the default world live (env SCANHD_DATA_DIR)",
    )


def _synth(arguments: argparse.Namespace) -> None:
    generate_world(
        arguments.out,
        seed=arguments.seed,
        size="small" if arguments.small else "default",
        overwrite=arguments.overwrite,
    )
    print(f"wrote {arguments.out / 'manifest.jsonl'}")


def _train(arguments: argparse.Namespace) -> None:
    profile = load_profile(arguments.profile)
    data = arguments.data or default_world(arguments.data_dir)
    dataset = read_dataset(data, profile)
    encoder = build_encoder(
        arguments.encoder,
        clip_model=arguments.clip_model,
        clip_checkpoint=arguments.clip_checkpoint,
    )
    cache = EmbeddingCache(arguments.data_dir / "embeddings", encoder)
    model = train_model(
        dataset, profile, encoder, cache, arguments.config, progress=not arguments.quiet
    )
    artifact.save(arguments.out, model.recommender, model.manifest)
    print(
        f"model {model.version} -> {arguments.out} "
        f"({len(dataset)} samples; validation average Exact {model.validation_exact:.1f}%)"
    )


def _evaluate(arguments: argparse.Namespace) -> None:
    # Imported here only: the baselines load torch and the report matplotlib, which no other
    # command needs (they start seconds sooner), and which only the eval extra installs.
    try:
        from scanhd.baselines import Features
        from scanhd.evaluation import EvaluationConfig, build_report, evaluate, write_report
    except ModuleNotFoundError as error:
        top = (error.name or "").partition(".")[0]
        if top not in EVAL_EXTRA_MODULES:
            raise
        raise MissingExtraError("evaluate", "eval", top) from error

    if arguments.seeds < 1:
        raise DatasetError("--seeds", "must be at least 1")
    if arguments.jobs < 1:
        raise DatasetError("--jobs", "must be at least 1")
    profile = load_profile(arguments.profile)
    data = arguments.data or default_world(
        arguments.data_dir, "small" if arguments.quick else "default"
    )
    dataset = read_dataset(data, profile)
    encoder = build_encoder(
        arguments.encoder,
        clip_model=arguments.clip_model,
        clip_checkpoint=arguments.clip_checkpoint,
    )
    cache = EmbeddingCache(arguments.data_dir / "embeddings", encoder)
    images, texts = embed_dataset(dataset, cache, progress=not arguments.quiet)
    config = (
        EvaluationConfig(training=QUICK_TRAINING, fractions=QUICK_FRACTIONS)
        if arguments.quick
        else EvaluationConfig()
    )
    config = replace(config, seeds=arguments.seeds)
    annotations = annotate_dataset(
        dataset, encoder, cache, config.training, progress=not arguments.quiet
    )
    features = Features(images, texts, tuple(dataset.column("instruction")), annotations)
    raw = evaluate(
        dataset, features, profile, config, progress=not arguments.quiet, jobs=arguments.jobs
    )
    context = {
        "data": {
            "directory": str(data),
            "samples": len(dataset),
            "keys": len(set(dataset.column("key"))),
            "content_hash": dataset.content_hash,
        },
        "encoder": encoder.name,
        "encoder_fingerprint": encoder.fingerprint(),
        "seeds": config.seeds,
        "dim": config.training.dim,
        "default_binding": config.training.binding,
        "training": asdict(config.training),
    }
    report = build_report(raw, profile, context)
    write_report(arguments.out, report, profile)
    row = report["splits"]["row"]
    print(f"report: {arguments.out / 'report.md'}")
    for method in ("scanhd", "early_fusion", "rule_lookup"):
        if method in row:
            print(f"  row split, {method}: average Exact {row[method]['average']['exact'][0]:.1f}%")


def _recommend(arguments: argparse.Namespace) -> None:
    loaded = artifact.load(arguments.model)
    encoder = _encoder_for(loaded, arguments)
    artifact.ensure_encoder(loaded.manifest, encoder.fingerprint(), str(arguments.model))
    if arguments.batch is not None:
        requests = _read_batch(arguments.batch, encoder.decode_size)
    else:
        image = read_image(arguments.image, min_size=encoder.decode_size)
        requests = [(image, check_instruction(arguments.instruction))]
    recommendations = loaded.recommender.recommend(
        encoder.encode_images([image for image, _ in requests]),
        encoder.encode_texts([text for _, text in requests]),
    )
    lines = [json.dumps(r.to_json(loaded.version)) for r in recommendations]
    if arguments.batch is None:
        print(json.dumps(recommendations[0].to_json(loaded.version), indent=2))
    elif arguments.output is not None:
        _write_atomically(arguments.output, "".join(line + "\n" for line in lines))
    else:
        sys.stdout.write("".join(line + "\n" for line in lines))


def _encoder_for(loaded: artifact.ModelArtifact, arguments: argparse.Namespace) -> Encoder:
    name = loaded.manifest["encoder"]["name"]
    return build_encoder(
        name, clip_model=arguments.clip_model, clip_checkpoint=arguments.clip_checkpoint
    )


def _read_batch(path: Path, min_size: tuple[int, int]) -> list[tuple[Image.Image, str]]:
    """Read and check every request line before any is answered; image paths are as given,
    photos are decoded to no less than ``min_size``."""
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DatasetError(source, f"cannot be read ({exc.strerror})") from exc
    requests = []
    for number, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        record = parse_record(line, source, number, ("image", "instruction"), "a request")
        if not isinstance(record["image"], str) or not record["image"]:
            raise DatasetError(source, "must be a file path", number, "image")
        try:
            instruction = check_instruction(record["instruction"])
        except ScanHDError as exc:
            raise DatasetError(source, str(exc), number, "instruction") from exc
        try:
            image = read_image(record["image"], min_size=min_size)
        except ScanHDError as exc:
            raise DatasetError(source, str(exc), number, "image") from exc
        requests.append((image, instruction))
    if not requests:
        raise DatasetError(source, "has no requests")
    return requests


def _write_atomically(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


if __name__ == "__main__":
    raise SystemExit(main())
