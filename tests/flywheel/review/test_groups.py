"""A key reviewed once: the views of one key claimed, decided and accepted together, on a real
database (SQLite file and PostgreSQL)."""

from __future__ import annotations

import threading
from datetime import timedelta
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from flywheel.checks.margins import ParameterMargin
from flywheel.errors import ConflictError, InvalidInputError
from flywheel.intake import intake_recommendation
from flywheel.review import groups, queue
from flywheel.review.bulk import accept_selection
from flywheel.review.verdicts import VerdictInput, ViewVerdict, decide_group
from flywheel.store import review_items, samples
from flywheel.store.database import transaction
from flywheel.store.models import ReviewItem, Sample, SampleEvent, Verdict
from flywheel.store.photo_directory import DirectoryPhotoStore
from scanhd.profile import SensorProfile
from tests.flywheel.review.test_queue import add_sample, failing_physical
from tests.flywheel.store.conftest import ADVICE, add_recommendation
from tests.flywheel.store.conftest import sessions as sessions  # the shared database fixture

CHECK_FAILURE = {"name": "physical", "passed": False, "reason": "test"}


def queued_key(
    sessions: sessionmaker[Session],
    tmp_path: Path,
    key: str,
    views: int = 3,
    *,
    first_seed: int = 0,
    reasons: list[dict[str, Any]] | None = None,
    uncertainty: float = 0.1,
    object_id: str | None = None,
    source: str = "check",
    margin: dict[str, Any] | None = None,
) -> list[str]:
    """``views`` samples of ``key`` (one photo each), each queued; their item ids.

    ``margin`` is the smallest parameter margin the checks' model gave every view."""
    photos = DirectoryPhotoStore(tmp_path / "photos")
    ids = []
    with transaction(sessions) as session:
        for seed in range(first_seed, first_seed + views):
            sample = add_sample(session, photos, seed, key=key, object_id=object_id)
            if margin is not None:
                sample.checks = [{"name": "label_error", "passed": True, "margin": margin}]
            item = queue.enqueue(
                session,
                source=source,
                reasons=reasons or [CHECK_FAILURE],
                uncertainty=uncertainty,
                sample_id=sample.id,
            )
            ids.append(item.id)
    return ids


def judge(
    session: Session,
    key: str,
    verdict: VerdictInput,
    profile: SensorProfile,
    exceptions: tuple[ViewVerdict, ...] = (),
    reviewer: str = "ana",
) -> Any:
    return decide_group(
        session,
        key,
        reviewer,
        verdict,
        exceptions=exceptions,
        profile=profile,
        check_sample=failing_physical,
    )


def statuses(sessions: sessionmaker[Session], item_ids: list[str]) -> list[str]:
    with sessions() as session:
        return [review_items.get_item(session, item_id).status for item_id in item_ids]


def test_the_views_of_a_key_are_one_group_in_the_queue(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    views = queued_key(sessions, tmp_path, "k0001-board", 3)
    alone = queued_key(sessions, tmp_path, "k0002-bracket", 1, first_seed=3)
    with sessions() as session:
        page = groups.list_groups(session)
    assert page.count == 2
    by_key = {group.key: [item.id for item in group.items] for group in page.groups}
    assert by_key == {"k0001-board": views, "k0002-bracket": alone}


def test_one_claim_covers_every_view_and_is_refused_as_a_whole(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    views = queued_key(sessions, tmp_path, "k0001-board", 3)
    with transaction(sessions) as session:
        group = groups.claim_group(session, "k0001-board", "ana")
    assert {(item.status, item.claimed_by) for item in group.items} == {("claimed", "ana")}
    with sessions() as session:
        assert groups.list_groups(session).count == 0
        assert [g.key for g in groups.claimed_groups(session)] == ["k0001-board"]
    with pytest.raises(ConflictError, match="claimed by ana"), transaction(sessions) as session:
        groups.claim_group(session, "k0001-board", "ben")
    # One view held by someone else: the group's claim takes none of the others.
    with transaction(sessions) as session:
        groups.release_group(session, "k0001-board", "ana")
        queue.claim(session, views[1], "ben")
    with pytest.raises(ConflictError, match="claimed by ben"), transaction(sessions) as session:
        groups.claim_group(session, "k0001-board", "ana")
    assert statuses(sessions, views) == ["open", "claimed", "open"]
    # An expired lease is nobody's claim.
    with transaction(sessions) as session:
        queue.claim(session, views[1], "ben", lease=timedelta(seconds=-1))
    with transaction(sessions) as session:
        group = groups.claim_group(session, "k0001-board", "ana")
    assert {item.claimed_by for item in group.items} == {"ana"}


def test_one_verdict_decides_every_view_with_a_per_view_exception(
    sessions: sessionmaker[Session], tmp_path: Path, profile: SensorProfile
) -> None:
    views = queued_key(sessions, tmp_path, "k0001-board", 3)
    with transaction(sessions) as session:
        groups.claim_group(session, "k0001-board", "ana")
    corrected = {**ADVICE, "exposure_time": 60}
    with transaction(sessions) as session:
        outcomes = judge(
            session,
            "k0001-board",
            VerdictInput("accept"),
            profile,
            (ViewVerdict(views[2], VerdictInput("revise", parameters=corrected)),),
        )
    assert [outcome.verdict.decision for outcome in outcomes] == ["accept", "accept", "revise"]
    assert statuses(sessions, views) == ["done", "done", "done"]
    with sessions() as session:
        verdicts = session.scalars(select(Verdict).order_by(Verdict.created_at)).all()
        assert sorted(v.item_id for v in verdicts) == sorted(views)
        items = [review_items.get_item(session, item_id) for item_id in views]
        accepted = [session.get(Sample, item.sample_id) for item in items[:2]]
        assert [sample.status for sample in accepted if sample] == ["canonical", "canonical"]
        revised = session.scalar(select(Sample).where(Sample.revises == items[2].sample_id))
        assert revised is not None and revised.parameters == corrected
        assert revised.status == "canonical" and revised.key == "k0001-board"
        assert groups.list_groups(session).count == 0


def test_an_exception_naming_a_view_of_another_key_is_refused_by_name(
    sessions: sessionmaker[Session], tmp_path: Path, profile: SensorProfile
) -> None:
    views = queued_key(sessions, tmp_path, "k0001-board", 2)
    [other] = queued_key(sessions, tmp_path, "k0002-bracket", 1, first_seed=2)
    with transaction(sessions) as session:
        groups.claim_group(session, "k0001-board", "ana")
    for stranger, match in (
        (other, f"item {other} is a view of key k0002-bracket, not of key k0001-board"),
        ("no-such-item", "item no-such-item is no view of key k0001-board"),
    ):
        exceptions = (
            ViewVerdict(views[0], VerdictInput("reject")),
            ViewVerdict(stranger, VerdictInput("reject")),
        )
        with pytest.raises(InvalidInputError) as caught, transaction(sessions) as session:
            judge(session, "k0001-board", VerdictInput("accept"), profile, exceptions)
        assert match in str(caught.value) and caught.value.field == "views[1].item_id"
    assert statuses(sessions, views) == ["claimed", "claimed"]
    with sessions() as session:
        assert session.scalar(select(Verdict)) is None
        assert {row.status for row in session.scalars(select(Sample))} == {"candidate"}


def race_group_verdicts(
    sessions: sessionmaker[Session], profile: SensorProfile, key: str
) -> dict[str, str]:
    """The holder sends accept and reject for the group at the same moment: each outcome."""
    barrier = threading.Barrier(2)
    outcomes: dict[str, str] = {}

    def send(decision: str) -> None:
        barrier.wait()
        try:
            with transaction(sessions) as session:
                judge(session, key, VerdictInput(decision), profile)
            outcomes[decision] = "done"
        except ConflictError as exc:
            outcomes[decision] = str(exc)

    threads = [threading.Thread(target=send, args=(d,)) for d in ("accept", "reject")]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return outcomes


def test_two_group_verdicts_sent_at_once_settle_the_group_once(
    sessions: sessionmaker[Session], tmp_path: Path, profile: SensorProfile
) -> None:
    for round_ in range(4):
        key = f"k{round_:04d}-board"
        views = queued_key(sessions, tmp_path, key, 3, first_seed=3 * round_)
        with transaction(sessions) as session:
            groups.claim_group(session, key, "ana")
        outcomes = race_group_verdicts(sessions, profile, key)
        assert list(outcomes.values()).count("done") == 1, outcomes
        assert any("already decided" in text for text in outcomes.values()), outcomes
        winner = "canonical" if outcomes["accept"] == "done" else "rejected"
        with sessions() as session:
            verdicts = session.scalars(select(Verdict).where(Verdict.item_id.in_(views))).all()
            assert len(verdicts) == 3
            for item_id in views:
                sample = session.get(Sample, review_items.get_item(session, item_id).sample_id)
                assert sample is not None and sample.status == winner
                changes = [e.changes.get("status") for e in samples.history(session, sample.id)]
                assert changes[1:] == [["candidate", winner]]


def test_filters_select_groups_by_any_view_and_sorts_order_them(
    sessions: sessionmaker[Session], tmp_path: Path, profile: SensorProfile
) -> None:
    knowledge = [{"name": "knowledge", "passed": False, "reason": "test"}]
    board = queued_key(
        sessions,
        tmp_path,
        "k0001-board",
        2,
        object_id="gpu_board",
        margin={"parameter": "exposure_time", "margin": 0.3},
    )
    bracket = queued_key(
        sessions,
        tmp_path,
        "k0002-bracket",
        2,
        first_seed=2,
        object_id="bracket",
        reasons=knowledge,
        margin={"parameter": "light_intensity", "margin": 0.02},
    )
    with transaction(sessions) as session:
        record = add_recommendation(session, DirectoryPhotoStore(tmp_path / "photos"), seed=7)
        record.cell_id, record.review_recommended, record.review_uncertainty = "cell-7", True, 0.5
        exposure = {"value": 60, "scores": {"60": 0.5, "120": 0.45}, "margin": 0.05}
        record.parameters = {**record.parameters, "exposure_time": exposure}
        live = intake_recommendation(session, record)
        assert live is not None and live.group_key == live.id
        feedback = add_sample(
            session, DirectoryPhotoStore(tmp_path / "photos"), 8, key="k0003-clip"
        )
        urgent = queue.enqueue(
            session, source="feedback", reasons=[], uncertainty=0.2, sample_id=feedback.id
        )

    def keys(selection: groups.QueueFilter | None = None, sort: str = "priority") -> list[str]:
        with sessions() as session:
            page = groups.list_groups(session, selection or groups.QueueFilter(), sort=sort)
        return [group.key for group in page.groups]

    assert keys() == ["k0003-clip", "k0002-bracket", "k0001-board", live.id]
    # Least sure first, by each key's closest call; a key without model scores last.
    assert keys(sort="margin") == ["k0002-bracket", live.id, "k0001-board", "k0003-clip"]
    with sessions() as session:
        closest = {g.key: g.closest for g in groups.list_groups(session).groups}
    assert closest["k0002-bracket"] == ParameterMargin("light_intensity", 0.02)
    assert closest[live.id] == ParameterMargin("exposure_time", 0.05)
    assert closest["k0003-clip"] is None
    assert keys(groups.QueueFilter(source="live")) == [live.id]
    assert keys(groups.QueueFilter(cell_id="cell-7")) == [live.id]
    assert keys(groups.QueueFilter(criterion="knowledge")) == ["k0002-bracket"]
    assert keys(groups.QueueFilter(object_id="gpu_board")) == ["k0001-board"]
    assert keys(groups.QueueFilter(source="check", criterion="physical")) == ["k0001-board"]
    # One view matching is enough: a new failure of one bracket view selects its whole key.
    with transaction(sessions) as session:
        queue.enqueue(
            session,
            source="check",
            reasons=[CHECK_FAILURE],
            uncertainty=0.0,
            sample_id=review_items.get_item(session, bracket[1]).sample_id,
        )
    assert keys(groups.QueueFilter(criterion="physical")) == ["k0002-bracket", "k0001-board"]
    with sessions() as session, pytest.raises(InvalidInputError, match="sort"):
        groups.list_groups(session, sort="age")
    assert board and urgent


def test_bulk_accept_writes_a_verdict_and_audit_rows_per_view_and_skips_held_keys(
    sessions: sessionmaker[Session], tmp_path: Path, profile: SensorProfile
) -> None:
    board = queued_key(sessions, tmp_path, "k0001-board", 3, object_id="gpu_board")
    held = queued_key(sessions, tmp_path, "k0002-board", 2, first_seed=3, object_id="gpu_board")
    other = queued_key(sessions, tmp_path, "k0003-bracket", 1, first_seed=5, object_id="bracket")
    with transaction(sessions) as session:
        queue.claim(session, held[0], "ben")
    outcome = accept_selection(
        sessions,
        groups.QueueFilter(object_id="gpu_board"),
        "ana",
        lease=timedelta(minutes=1),
        profile=profile,
        check_sample=failing_physical,
    )
    assert outcome.accepted == {"k0001-board": 3}
    assert statuses(sessions, board) == ["done"] * 3
    assert statuses(sessions, held + other) == ["claimed", "open", "open"]
    with sessions() as session:
        verdicts = session.scalars(select(Verdict)).all()
        assert sorted(v.item_id for v in verdicts) == sorted(board)
        assert {(v.reviewer, v.decision) for v in verdicts} == {("ana", "accept")}
        for verdict in verdicts:
            events = session.scalars(
                select(SampleEvent).where(SampleEvent.sample_id == verdict.sample_id)
            ).all()
            assert [(e.actor, e.changes) for e in events if e.action == "status"] == [
                ("ana", {"status": ["candidate", "canonical"]})
            ]
        assert session.scalar(select(ReviewItem).where(ReviewItem.status == "done")) is not None
    with pytest.raises(InvalidInputError, match="needs a filter"):
        accept_selection(
            sessions,
            groups.QueueFilter(),
            "ana",
            lease=timedelta(minutes=1),
            profile=profile,
            check_sample=failing_physical,
        )
