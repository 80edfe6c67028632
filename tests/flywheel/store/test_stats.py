"""The flywheel's figures from stored rows (both backends): queue and verdicts by hour, alarms by
criterion and how often reviewers confirmed them, held-out Exact per version, corrections learned
per retrain."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from flywheel.review import queue
from flywheel.store import samples, versions
from flywheel.store.database import transaction
from flywheel.store.models import Contribution, ModelVersion, RetrainJob, Verdict
from flywheel.store.photo_directory import DirectoryPhotoStore
from flywheel.store.stats import (
    AlarmFigures,
    FlywheelStats,
    ModelExact,
    QueuePoint,
    RetrainFigures,
    flywheel_stats,
)
from tests.flywheel.store.conftest import ADVICE, manifest
from tests.photos import encoded

NOW = datetime(2026, 12, 17, 12, 30, tzinfo=UTC)


def at(hour: int, minute: int) -> datetime:
    return NOW.replace(hour=hour, minute=minute)


def exact(base: float) -> dict[str, float]:
    return {name: base + index for index, name in enumerate(ADVICE)}


def holdout(samples_: int, parent: float, candidate: float) -> dict[str, Any]:
    return {
        "samples": samples_,
        "parent": parent + 2,  # the mean of exact(parent)
        "candidate": candidate + 2,
        "allowed_drop": 0.5,
        "exact": {"parent": exact(parent), "candidate": exact(candidate)},
    }


def add_sample(session: Session, sha256: str, *, revises: str | None = None) -> str:
    row = samples.add_sample(
        session,
        samples.SampleInput(
            instruction="check the solder joints",
            photo_sha256=sha256,
            parameters=ADVICE,
            provenance="review" if revises else "import",
        ),
        actor="test",
        reason="test",
        revises=revises,
    )
    return row.id


def review(
    session: Session,
    sample_id: str,
    reasons: list[str],
    created: datetime,
    decided: tuple[str, datetime] | None = None,
) -> None:
    item = queue.enqueue(
        session,
        source="check",
        reasons=[{"name": name, "passed": False, "reason": "test"} for name in reasons],
        uncertainty=0.5,
        sample_id=sample_id,
    )
    item.created_at = created
    if decided is not None:
        decision, when = decided
        item.status, item.closed_at = "done", when
        session.add(
            Verdict(
                item_id=item.id,
                sample_id=sample_id,
                reviewer="ana",
                decision=decision,
                feedback=[],
                created_at=when,
            )
        )
    session.flush()


def add_version(session: Session, version: str, parent: str | None, created: datetime) -> None:
    versions.add_version(session, version.encode(), manifest(version, parent=parent))
    row = session.get(ModelVersion, version)
    assert row is not None
    row.created_at = created


def add_job(session: Session, started: datetime, **fields: Any) -> None:
    session.add(RetrainJob(started_at=started, finished_at=started, started_by="test", **fields))


def test_the_figures_follow_the_stored_rows(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    with transaction(sessions) as session:
        sha256 = DirectoryPhotoStore(tmp_path / "photos").put(session, encoded("JPEG", seed=1))
        plain = add_sample(session, sha256)
        first, second = (add_sample(session, sha256, revises=plain) for _ in range(2))
        a, b, c, d = (add_sample(session, sha256) for _ in range(4))
        review(session, a, ["knowledge", "appearance"], at(9, 10), ("revise", at(10, 20)))
        # Two reasons of one criterion count the item once.
        review(session, b, ["knowledge", "knowledge"], at(9, 40), ("accept", at(11, 5)))
        review(session, c, ["outcome"], at(10, 15))
        review(session, d, ["appearance"], at(11, 30), ("reject", at(12, 10)))

        for version, parent, hour in (("v1", None, 8), ("v2", "v1", 9), ("v3", "v2", 10)):
            add_version(session, version, parent, at(hour, 0))
        add_version(session, "v4", "v2", at(11, 0))
        versions.set_active(session, "v4", "test")
        for version, learned in (("v2", [first, plain]), ("v3", [first, second, plain])):
            session.add_all(
                Contribution(sample_id=s, model_version=version, action="learned") for s in learned
            )
        session.add(Contribution(sample_id=second, model_version="v4", action="learned"))
        session.add(Contribution(sample_id=first, model_version="v4", action="unlearned"))
        add_job(
            session,
            at(9, 0),
            kind="incremental",
            status="promoted",
            promoted=True,
            parent_version="v1",
            candidate_version="v2",
            report={"holdout": holdout(20, 50.0, 60.0), "changes": {"learned": 2, "unlearned": 0}},
        )
        add_job(
            session,
            at(10, 0),
            kind="full",
            status="rejected",
            promoted=False,
            parent_version="v2",
            candidate_version="v3",
            report={"holdout": holdout(20, 60.0, 55.0), "changes": {"learned": 3, "unlearned": 0}},
        )
        add_job(
            session,
            at(11, 0),
            kind="incremental",
            status="promoted",
            promoted=True,
            parent_version="v2",
            candidate_version="v4",
            report={"holdout": holdout(30, 61.0, 70.0), "changes": {"learned": 1, "unlearned": 1}},
        )
        add_job(  # nothing new to learn: no candidate
            session,
            at(12, 0),
            kind="incremental",
            status="skipped",
            promoted=False,
            parent_version="v4",
            report={"skipped": True, "changes": {"learned": 0}},
        )

    with sessions() as session:
        stats = flywheel_stats(session, NOW)

    assert stats.step == "hour"
    assert stats.queue == [
        QueuePoint(at(9, 0), 2, {}),
        QueuePoint(at(10, 0), 2, {"revise": 1}),
        QueuePoint(at(11, 0), 2, {"accept": 1}),
        QueuePoint(at(12, 0), 1, {"reject": 1}),
    ]
    assert stats.alarms == [
        AlarmFigures("appearance", raised=2, decided=2, confirmed=2, agreement=100.0),
        AlarmFigures("knowledge", raised=2, decided=2, confirmed=1, agreement=50.0),
        AlarmFigures("outcome", raised=1, decided=0, confirmed=0, agreement=None),
    ]
    # v2 was scored again as the parent of later retrains: the latest measurement stands.
    assert stats.models == [
        ModelExact("v1", at(8, 0), False, 20, 52.0, exact(50.0)),
        ModelExact("v2", at(9, 0), False, 30, 63.0, exact(61.0)),
        ModelExact("v3", at(10, 0), False, 20, 57.0, exact(55.0)),
        ModelExact("v4", at(11, 0), True, 30, 72.0, exact(70.0)),
    ]
    # The full retrain learned the first correction again; only the second was new to it.
    assert [
        (r.version, r.kind, r.promoted, r.corrections, r.learned, r.unlearned)
        for r in stats.retrains
    ] == [
        ("v2", "incremental", True, 1, 2, 0),
        ("v3", "full", False, 1, 3, 0),
        ("v4", "incremental", True, 1, 1, 1),
    ]
    assert all(isinstance(r, RetrainFigures) for r in stats.retrains)


def test_a_long_history_is_counted_by_day(sessions: sessionmaker[Session], tmp_path: Path) -> None:
    with transaction(sessions) as session:
        sha256 = DirectoryPhotoStore(tmp_path / "photos").put(session, encoded("JPEG", seed=2))
        review(session, add_sample(session, sha256), ["physical"], NOW - timedelta(days=3))
    with sessions() as session:
        stats = flywheel_stats(session, NOW)
    assert stats.step == "day"
    assert [(point.start.day, point.waiting) for point in stats.queue] == [
        (14, 1),
        (15, 1),
        (16, 1),
        (17, 1),
    ]


def test_an_empty_store_has_no_figures(sessions: sessionmaker[Session]) -> None:
    with sessions() as session:
        assert flywheel_stats(session, NOW) == FlywheelStats("hour", [], [], [], [])
