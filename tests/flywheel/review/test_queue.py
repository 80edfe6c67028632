"""The review queue and verdicts on a real database (SQLite file and PostgreSQL)."""

from __future__ import annotations

import threading
from datetime import timedelta
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import ConflictError, InvalidInputError
from flywheel.review import queue
from flywheel.review.verdicts import FeedbackNote, VerdictInput, decide
from flywheel.store import review_items, samples
from flywheel.store.database import transaction
from flywheel.store.models import ReviewItem, Sample, Verdict
from flywheel.store.photo_directory import DirectoryPhotoStore
from flywheel.store.photos import PhotoStore
from scanhd.errors import InvalidConfigurationError
from scanhd.profile import SensorProfile, load_profile
from tests.flywheel.store.conftest import ADVICE
from tests.flywheel.store.conftest import sessions as sessions  # the shared database fixture
from tests.photos import encoded


def add_sample(session: Session, photos: PhotoStore, seed: int = 0, **changes: Any) -> Sample:
    data = encoded("JPEG", seed=seed)
    sha256 = photos.put(session, data)
    fields: dict[str, Any] = {
        "instruction": "check the solder joints up close",
        "photo_sha256": sha256,
        "parameters": dict(ADVICE),
        "provenance": "world",
        "key": f"k{seed:04d}",
    }
    fields.update(changes)
    return samples.add_sample(
        session, samples.SampleInput(**fields), actor="test", reason="test sample"
    )


def queued(
    sessions: sessionmaker[Session], tmp_path: Path, count: int, **options: Any
) -> list[str]:
    photos = DirectoryPhotoStore(tmp_path / "photos")
    ids = []
    with transaction(sessions) as session:
        for seed in range(count):
            sample = add_sample(session, photos, seed)
            item = queue.enqueue(
                session,
                source=options.get("source", "check"),
                reasons=[{"name": "instruction", "passed": False, "reason": "test"}],
                uncertainty=options.get("uncertainty", 0.1 * seed),
                sample_id=sample.id,
            )
            ids.append(item.id)
    return ids


def failing_physical(session: Session, sample: Sample) -> list[dict[str, Any]]:
    """The physical check's verdict on the stored sample (the real profile decides)."""
    try:
        load_profile().encode(sample.parameters)
    except InvalidConfigurationError as exc:
        return [{"name": "physical", "passed": False, "reason": str(exc), "score": 1.0}]
    passed = sample.parameters["exposure_time"] != 240  # a rule the tests can steer
    reason = "ok" if passed else "exposure 240 us is flagged in this test"
    return [{"name": "physical", "passed": passed, "reason": reason, "score": 0.5}]


def test_the_queue_orders_by_priority_then_uncertainty(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    ids = queued(sessions, tmp_path, 3)
    with transaction(sessions) as session:
        sample = add_sample(session, DirectoryPhotoStore(tmp_path / "photos"), 9)
        urgent = queue.enqueue(
            session, source="feedback", reasons=[], uncertainty=0.0, sample_id=sample.id
        ).id
    with sessions() as session:
        page = review_items.list_queue(session)
    assert page.count == 4
    assert [item.id for item in page.items] == [urgent, ids[2], ids[1], ids[0]]


def test_enqueueing_an_item_twice_merges_the_reasons(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    [item_id] = queued(sessions, tmp_path, 1)
    with transaction(sessions) as session:
        item = review_items.get_item(session, item_id)
        again = queue.enqueue(
            session,
            source="feedback",
            reasons=[{"name": "outcome", "passed": False, "reason": "saturated"}],
            uncertainty=0.9,
            sample_id=item.sample_id,
        )
        assert again.id == item_id
        assert [reason["name"] for reason in again.reasons] == ["instruction", "outcome"]


def test_two_reviewers_claiming_at_once_never_hold_the_same_item(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    ids = queued(sessions, tmp_path, 3)
    held: dict[str, list[str]] = {"ana": [], "ben": []}
    barrier = threading.Barrier(2)

    def reviewer(name: str) -> None:
        barrier.wait()
        for item_id in ids:
            try:
                with transaction(sessions) as session:
                    queue.claim(session, item_id, name)
                held[name].append(item_id)
            except ConflictError:
                continue

    threads = [threading.Thread(target=reviewer, args=(name,)) for name in held]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sorted(held["ana"] + held["ben"]) == sorted(ids)
    assert not set(held["ana"]) & set(held["ben"])


def test_a_claim_blocks_others_until_released_or_expired(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    first, second = queued(sessions, tmp_path, 2)
    with transaction(sessions) as session:
        queue.claim(session, first, "ana")
        queue.claim(session, second, "ana", lease=timedelta(seconds=-1))
    with transaction(sessions) as session, pytest.raises(ConflictError, match="claimed by ana"):
        queue.claim(session, first, "ben")
    with transaction(sessions) as session:
        assert queue.claim(session, second, "ben").claimed_by == "ben"  # the lease had expired
    with transaction(sessions) as session, pytest.raises(ConflictError, match="not claimed"):
        queue.release(session, first, "ben")
    with transaction(sessions) as session:
        queue.release(session, first, "ana")
    with transaction(sessions) as session:
        assert queue.claim(session, first, "ben").claimed_by == "ben"


def test_a_verdict_needs_the_callers_claim(
    sessions: sessionmaker[Session], tmp_path: Path, profile: SensorProfile
) -> None:
    [item_id] = queued(sessions, tmp_path, 1)
    with transaction(sessions) as session, pytest.raises(ConflictError, match="claim it first"):
        decide(
            session,
            item_id,
            "ana",
            VerdictInput("accept"),
            profile=profile,
            check_sample=failing_physical,
        )


def race_verdicts(
    sessions: sessionmaker[Session], profile: SensorProfile, item_id: str
) -> dict[str, str]:
    """The holder sends accept and reject at the same moment: each decision's outcome."""
    barrier = threading.Barrier(2)
    outcomes: dict[str, str] = {}

    def send(decision: str) -> None:
        barrier.wait()
        try:
            with transaction(sessions) as session:
                decide(
                    session,
                    item_id,
                    "ana",
                    VerdictInput(decision),
                    profile=profile,
                    check_sample=failing_physical,
                )
            outcomes[decision] = "done"
        except ConflictError as exc:
            outcomes[decision] = str(exc)

    threads = [threading.Thread(target=send, args=(d,)) for d in ("accept", "reject")]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return outcomes


def test_two_verdicts_sent_at_once_settle_the_item_once(
    sessions: sessionmaker[Session], tmp_path: Path, profile: SensorProfile
) -> None:
    for item_id in queued(sessions, tmp_path, 8):
        with transaction(sessions) as session:
            queue.claim(session, item_id, "ana")
        outcomes = race_verdicts(sessions, profile, item_id)
        assert list(outcomes.values()).count("done") == 1, outcomes
        assert any("already decided" in text for text in outcomes.values()), outcomes
        with sessions() as session:
            verdicts = session.scalars(select(Verdict).where(Verdict.item_id == item_id)).all()
            assert len(verdicts) == 1
            item = session.get(ReviewItem, item_id)
            assert item is not None and item.status == "done"
            sample = session.get(Sample, item.sample_id)
            assert sample is not None
            winner = "canonical" if outcomes["accept"] == "done" else "rejected"
            assert sample.status == winner
            history = samples.history(session, sample.id)
            # After the row's creation, one change of status: the winner's.
            changes = [event.changes.get("status") for event in history[1:]]
            assert changes == [["candidate", winner]]


def decided(
    sessions: sessionmaker[Session],
    item_id: str,
    verdict: VerdictInput,
    profile: SensorProfile,
    reviewer: str = "ana",
) -> tuple[Sample | None, str | None]:
    with transaction(sessions) as session:
        queue.claim(session, item_id, reviewer)
    with transaction(sessions) as session:
        outcome = decide(
            session, item_id, reviewer, verdict, profile=profile, check_sample=failing_physical
        )
        requeued = outcome.requeued.id if outcome.requeued is not None else None
        return outcome.sample, requeued


def test_accept_and_reject_settle_the_sample_and_close_the_item(
    sessions: sessionmaker[Session], tmp_path: Path, profile: SensorProfile
) -> None:
    accepted_item, rejected_item = queued(sessions, tmp_path, 2)
    accepted, _ = decided(sessions, accepted_item, VerdictInput("accept"), profile)
    note = FeedbackNote("appearance", "the named region is not on this part")
    rejected, _ = decided(
        sessions, rejected_item, VerdictInput("reject", feedback=(note,)), profile
    )
    assert accepted is not None and rejected is not None
    with sessions() as session:
        assert session.get(Sample, accepted.id).status == "canonical"  # type: ignore[union-attr]
        assert session.get(Sample, rejected.id).status == "rejected"  # type: ignore[union-attr]
        assert review_items.list_queue(session).count == 0
        verdict = session.scalar(select(Verdict).where(Verdict.item_id == rejected_item))
        assert verdict is not None
        assert verdict.feedback == [{"criterion": "appearance", "note": note.note}]
        events = samples.history(session, rejected.id)
        assert events[-1].changes == {"status": ["candidate", "rejected"]}
        assert events[-1].actor == "ana" and "appearance" in (events[-1].reason or "")


def test_a_revision_that_passes_the_checks_becomes_canonical(
    sessions: sessionmaker[Session], tmp_path: Path, profile: SensorProfile
) -> None:
    [item_id] = queued(sessions, tmp_path, 1)
    corrected = {**ADVICE, "exposure_time": 60}
    revision, requeued = decided(
        sessions, item_id, VerdictInput("revise", parameters=corrected), profile
    )
    assert revision is not None and requeued is None
    with sessions() as session:
        stored = session.get(Sample, revision.id)
        assert stored is not None and stored.status == "canonical"
        assert stored.parameters == corrected and stored.provenance == "review"
        original = session.get(Sample, stored.revises)
        assert original is not None and original.status == "rejected"
        assert [event.action for event in samples.history(session, stored.id)] == [
            "revised",
            "checked",
            "status",
        ]


def test_a_revision_that_still_fails_loops_until_the_round_limit(
    sessions: sessionmaker[Session], tmp_path: Path, profile: SensorProfile
) -> None:
    [item_id] = queued(sessions, tmp_path, 1)
    flagged = {**ADVICE, "exposure_time": 240}
    rounds = []
    for _ in range(3):
        revision, requeued = decided(
            sessions, item_id, VerdictInput("revise", parameters=flagged), profile
        )
        assert revision is not None
        rounds.append(revision.id)
        if requeued is None:
            break
        item_id = requeued
    with sessions() as session:
        items = session.scalars(select(ReviewItem).order_by(ReviewItem.round)).all()
        assert [item.round for item in items] == [0, 1, 2]
        last = session.get(Sample, rounds[-1])
        assert last is not None and last.status == "rejected"
        assert "after 3 review rounds" in (samples.history(session, last.id)[-1].reason or "")


@pytest.mark.parametrize(
    ("verdict", "error", "match"),
    [
        (VerdictInput("revise"), InvalidInputError, "needs corrected parameters"),
        (VerdictInput("accept", parameters=dict(ADVICE)), InvalidInputError, "use revise"),
        (
            VerdictInput("revise", parameters={**ADVICE, "exposure_time": 90}),
            InvalidConfigurationError,
            "exposure_time",
        ),
        (
            VerdictInput("reject", feedback=(FeedbackNote("style", "x"),)),
            InvalidInputError,
            "criterion",
        ),
    ],
)
def test_bad_verdicts_are_refused_and_change_nothing(
    sessions: sessionmaker[Session],
    tmp_path: Path,
    profile: SensorProfile,
    verdict: VerdictInput,
    error: type[Exception],
    match: str,
) -> None:
    [item_id] = queued(sessions, tmp_path, 1)
    with transaction(sessions) as session:
        queue.claim(session, item_id, "ana")
    with transaction(sessions) as session, pytest.raises(error, match=match):
        decide(session, item_id, "ana", verdict, profile=profile, check_sample=failing_physical)
    with sessions() as session:
        assert session.scalar(select(Verdict)) is None
        assert review_items.get_item(session, item_id).status == "claimed"
        assert {row.status for row in session.scalars(select(Sample))} == {"candidate"}


def test_the_depth_by_status_counts_open_and_claimed_items_and_zero_for_none(
    sessions: sessionmaker[Session], tmp_path: Path, profile: SensorProfile
) -> None:
    with sessions() as session:
        assert review_items.depth_by_status(session) == {"open": 0, "claimed": 0}
    ids = queued(sessions, tmp_path, 4)
    with transaction(sessions) as session:
        for item_id in ids[:2]:
            queue.claim(session, item_id, "ana")
    with transaction(sessions) as session:
        decide(
            session,
            ids[0],
            "ana",
            VerdictInput("accept"),
            profile=profile,
            check_sample=failing_physical,
        )
    with sessions() as session:
        assert review_items.depth_by_status(session) == {"open": 2, "claimed": 1}
        assert review_items.depth(session) == 3
