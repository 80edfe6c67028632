"""The default world on disk: keys of (instance, slots, instruction, parameters), 27 photos each.

Planning is cheap and separate from rendering: :func:`plan_world` fixes every key (object,
task, target, wording, canonical parameters) from the seed alone, so its balance can be checked
without drawing a pixel. :func:`generate_world` then renders each key's instance in its 27 views
and writes ``manifest.jsonl`` and ``images/`` into a staging directory beside the output,
renamed into place only when everything is written.

Every random draw comes from a generator seeded with the world seed, the key index and a
purpose (plan, instance, the noise of view ``i``), so a key's content does not depend on which
worker renders it or in which order, and the same seed gives byte-identical output.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Literal

import numpy as np
from tqdm import tqdm

from flywheel.knowledge import (
    GENERIC_TARGET_NAMES,
    OBJECTS,
    Coverage,
    ObjectSpec,
    Parameters,
    Size,
    Slots,
    Task,
    canonical_parameters,
)
from flywheel.synth.instructions import compose_instruction
from flywheel.synth.photos import VIEWS, encode_jpeg, prepare_instance, render_views

WorldSize = Literal["default", "small"]

WORLD_SIZES: Mapping[str, int] = {"default": 192, "small": 18}
"""Keys per world size; every key has ``len(VIEWS)`` (27) photos."""

MANIFEST = "manifest.jsonl"
IMAGES = "images"
JPEG_QUALITY = 90

_PLAN, _INSTANCE, _NOISE = 0, 1, 2
_TASKS = tuple(Task)
_GENERIC_SHARE = {Coverage.GLOBAL: 0.55, Coverage.LOCAL: 0.3}
"""Chance that a key's target is a generic one, by coverage of its task.

A local scan of a generic region ("check the top side up close", "measure the perimeter") is
a common request at a cell; with it, close to half of the keys target a generic region."""
_NAMED_SHARE_GENERIC = 0.25
"""Chance that an instruction on a generic target names the object.

An operator standing at the cell rarely names the part in front of the robot, so three in
four such instructions leave the surface to the photo. With these shares (instead of 0.12 and
0.35) the photo decides the exposure and the light intensity visibly: on validation keys the
instruction-only ablation falls about 14 and 16 points below ScanHD on those two, where it fell
about 6.5 below in the earlier world (the evaluation section of the README)."""
_NAMED_SHARE_SPECIFIC = 0.75
"""Chance that an instruction on an object-specific region names the object."""
_LOCAL_GENERIC = tuple(name for name in GENERIC_TARGET_NAMES if name != "whole object")


@dataclass(frozen=True)
class KeyPlan:
    """One key of the world: what all its 27 views share."""

    index: int
    key: str
    obj: ObjectSpec
    slots: Slots
    instruction: str
    parameters: Parameters
    names_object: bool
    """Whether the instruction names the object (else only a region or the whole thing)."""


def plan_world(seed: int, keys: int) -> tuple[KeyPlan, ...]:
    """The keys of a world of ``keys`` keys, deterministic in ``seed``.

    Objects take turns, so every object has ``keys // 16`` or one more keys; the task of an
    object's ``r``-th key steps by 5 (coprime with 6), so each object meets every task once per
    six of its keys and the tasks stay balanced overall.
    """
    _check_seed(seed)
    plans = []
    for index in range(keys):
        object_index, turn = index % len(OBJECTS), index // len(OBJECTS)
        obj = OBJECTS[object_index]
        task = _TASKS[(object_index + 5 * turn + seed) % len(_TASKS)]
        rng = np.random.default_rng([seed, index, _PLAN])
        generic = rng.random() < _GENERIC_SHARE[task.coverage]
        target = _pick_target(obj, task, generic, rng)
        slots = Slots.for_task(task, target)
        named_share = _NAMED_SHARE_GENERIC if generic else _NAMED_SHARE_SPECIFIC
        names_object = bool(rng.random() < named_share)
        spoken = obj.spoken_names[int(rng.integers(len(obj.spoken_names)))]
        instruction = compose_instruction(slots, rng, object_name=spoken if names_object else None)
        plans.append(
            KeyPlan(
                index=index,
                key=f"k{index:04d}-{obj.id}",
                obj=obj,
                slots=slots,
                instruction=instruction,
                parameters=canonical_parameters(slots, obj),
                names_object=names_object,
            )
        )
    return tuple(plans)


def _pick_target(obj: ObjectSpec, task: Task, generic: bool, rng: np.random.Generator) -> str:
    """A target for ``task``: global scans take generic or large regions, local ones any region.

    A local scan never targets the whole object, which no wording could make local.
    """
    if generic:
        names = GENERIC_TARGET_NAMES if task.coverage is Coverage.GLOBAL else _LOCAL_GENERIC
    elif task.coverage is Coverage.GLOBAL:
        names = tuple(target.name for target in obj.targets if target.size is Size.LARGE)
    else:
        names = tuple(target.name for target in obj.targets)
    return names[int(rng.integers(len(names)))]


def generate_world(
    out_dir: str | os.PathLike[str],
    *,
    seed: int = 0,
    size: WorldSize | int = "default",
    progress: bool = True,
    overwrite: bool = False,
    workers: int | None = None,
) -> Path:
    """Write the world of ``size`` (a name of :data:`WORLD_SIZES` or a key count) to ``out_dir``.

    Returns the path. A key's content depends only on the seed and its index, so a smaller
    world is a prefix of a larger one with the same seed. Refuses (``FileExistsError``) an
    existing ``out_dir`` that is not an empty directory unless ``overwrite``; nothing appears at
    ``out_dir`` unless generation completes. ``workers`` defaults to two processes where two
    CPUs are available; one renders in-process.
    """
    keys = _key_count(size)
    target = Path(out_dir)
    if _occupied(target) and not overwrite:
        raise FileExistsError(
            f"{target} exists and is not empty; pass overwrite=True to replace it"
        )
    plans = plan_world(seed, keys)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(
        tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial", dir=target.parent)
    )
    try:
        (staging / IMAGES).mkdir()
        jobs = [_Job(seed=seed, plan=plan, root=str(staging)) for plan in plans]
        with (
            (staging / MANIFEST).open("w", encoding="utf-8", newline="\n") as manifest,
            tqdm(total=len(jobs) * len(VIEWS), unit="photo", disable=not progress) as bar,
        ):
            for lines in _run(jobs, min(2, os.cpu_count() or 1) if workers is None else workers):
                manifest.writelines(line + "\n" for line in lines)
                bar.update(len(lines))
        _move_into_place(staging, target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return target


@dataclass(frozen=True)
class _Job:
    seed: int
    plan: KeyPlan
    root: str


def default_world(data_dir: Path, size: Literal["default", "small"] = "default") -> Path:
    """The default world (or its small size) under ``data_dir``, generated on first use."""
    world = data_dir / "world" / size
    if not _current(world / MANIFEST):
        print(f"generating the {size} world in {world}", file=sys.stderr)
        generate_world(world, seed=0, size=size, overwrite=world.exists())
    return world


def _current(manifest: Path) -> bool:
    """Whether ``manifest`` is a world of this version: a world written before its lines gave
    the target's size is written again (same seed, same photos) rather than trained without it."""
    try:
        with manifest.open(encoding="utf-8") as lines:
            first = json.loads(lines.readline())
    except (OSError, ValueError):
        return False
    return isinstance(first, dict) and "size" in first


def _run(jobs: Sequence[_Job], workers: int) -> Iterator[list[str]]:
    """Render the jobs in order, in this process or in a pool of fresh processes."""
    if workers <= 1:
        yield from map(_render_key, jobs)
        return
    with get_context("spawn").Pool(workers) as pool:
        yield from pool.imap(_render_key, jobs)


def _render_key(job: _Job) -> list[str]:
    """Render one key's 27 photos into the staging directory; return its manifest lines."""
    plan = job.plan
    instance = prepare_instance(plan.obj, np.random.default_rng([job.seed, plan.index, _INSTANCE]))
    folder = Path(job.root) / IMAGES / plan.key
    folder.mkdir()
    lines = []
    for view, photo in render_views(instance, (job.seed, plan.index, _NOISE)):
        image = f"{IMAGES}/{plan.key}/{view.name}.jpg"
        (Path(job.root) / image).write_bytes(encode_jpeg(photo, JPEG_QUALITY))
        record = {
            "id": f"{plan.key}-{view.name}",
            "image": image,
            "instruction": plan.instruction,
            "parameters": plan.parameters,
            "slots": plan.slots.as_dict(),
            "object": plan.obj.id,
            "category": plan.obj.category.value,
            "surface": plan.obj.target(plan.slots.target).surface.value,
            "position": view.position,
            "rotation": view.rotation,
            "lighting": view.lighting.value,
            "key": plan.key,
            "size": plan.obj.target(plan.slots.target).size.value,
        }
        lines.append(json.dumps(record, ensure_ascii=False))
    return lines


def _key_count(size: WorldSize | int) -> int:
    if isinstance(size, str):
        if size not in WORLD_SIZES:
            raise ValueError(f"unknown world size {size!r}; known: {sorted(WORLD_SIZES)}")
        return WORLD_SIZES[size]
    if isinstance(size, bool) or not isinstance(size, int) or size < 1:
        raise ValueError(f"a world needs a positive number of keys, got {size!r}")
    return size


def _check_seed(seed: int) -> None:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"the seed must be a non-negative integer, got {seed!r}")


def _occupied(path: Path) -> bool:
    if not path.exists():
        return False
    return not path.is_dir() or any(path.iterdir())


def _move_into_place(staging: Path, target: Path) -> None:
    """Rename the finished staging directory to ``target``, replacing what was there."""
    if not target.exists():
        staging.rename(target)
        return
    retired = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent))
    retired.rmdir()
    target.rename(retired)
    staging.rename(target)
    if retired.is_dir():
        shutil.rmtree(retired)
    else:
        retired.unlink()
