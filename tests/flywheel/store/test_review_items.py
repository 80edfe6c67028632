"""Review items and verdicts added, items' rows read in bulk and their last verdicts, on a real
database (SQLite file and PostgreSQL)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import event
from sqlalchemy.orm import Session, sessionmaker

from flywheel.review import groups, queue
from flywheel.review.verdicts import VerdictInput, ViewVerdict
from flywheel.store.database import transaction
from flywheel.store.photo_directory import DirectoryPhotoStore
from flywheel.store.review_items import (
    add_item,
    add_verdict,
    get_item,
    item_rows,
    items_rows,
    last_group_decisions,
    last_verdict,
    reopen_item,
    reread_item,
)
from flywheel.store.vocabulary import Decision, ReviewSource
from scanhd.profile import SensorProfile
from tests.flywheel.review.test_groups import judge, queued_key
from tests.flywheel.review.test_queue import add_sample
from tests.flywheel.store.conftest import ADVICE, add_recommendation


@contextmanager
def counted_statements(session: Session) -> Iterator[list[str]]:
    """The SQL statements the session's connection runs inside the block."""
    statements: list[str] = []

    def count(_conn: Any, _cursor: Any, statement: str, *_: Any) -> None:
        statements.append(statement)

    engine = session.get_bind()
    event.listen(engine, "before_cursor_execute", count)
    try:
        yield statements
    finally:
        event.remove(engine, "before_cursor_execute", count)


def test_items_rows_keep_the_order_and_read_samples_and_recommendations_in_two_queries(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    sampled = queued_key(sessions, tmp_path, "k-rows", 12)
    with transaction(sessions) as session:
        photos = DirectoryPhotoStore(tmp_path / "photos")
        live = [
            queue.enqueue(
                session,
                source="live",
                reasons=[],
                uncertainty=0.5,
                recommendation_id=add_recommendation(session, photos, seed=20 + seed).id,
            ).id
            for seed in range(3)
        ]
    order = [live[0], *sampled[:6], live[1], *sampled[6:], live[2]]
    with sessions() as session:
        items = [get_item(session, item_id) for item_id in order]
        with counted_statements(session) as statements:
            rows = items_rows(session, items)
        assert len(statements) == 2
        assert [row.item.id for row in rows] == order
        for row in rows:
            if row.item.recommendation_id:
                assert row.sample is None and row.recommendation is not None
                assert row.recommendation.id == row.item.recommendation_id
                assert row.subject is row.recommendation
            else:
                assert row.recommendation is None and row.sample is not None
                assert row.sample.id == row.item.sample_id
                assert row.subject.instruction == "check the solder joints up close"
        assert item_rows(session, items[1]) == rows[1]
        assert items_rows(session, []) == []


def test_the_last_verdict_is_the_newest_with_the_sample_it_left(
    sessions: sessionmaker[Session], tmp_path: Path, profile: SensorProfile
) -> None:
    [item_id] = queued_key(sessions, tmp_path, "k-verdict", 1)
    with sessions() as session:
        assert last_verdict(session, item_id) is None
    with transaction(sessions) as session:
        groups.claim_group(session, "k-verdict", "ana")
    corrected = {**ADVICE, "exposure_time": 60}
    with transaction(sessions) as session:
        judge(session, "k-verdict", VerdictInput("revise", parameters=corrected), profile)
    with sessions() as session:
        found = last_verdict(session, item_id)
        assert found is not None
        verdict, sample = found
        assert verdict.item_id == item_id and verdict.decision == "revise"
        assert sample is not None and sample.id == verdict.revision_id
        assert sample.parameters == corrected


def test_the_last_group_decisions_are_those_of_the_latest_closing(
    sessions: sessionmaker[Session], tmp_path: Path, profile: SensorProfile
) -> None:
    views = queued_key(sessions, tmp_path, "k-group", 3)
    with sessions() as session:
        assert last_group_decisions(session, "k-group") == []
    with transaction(sessions) as session:
        groups.claim_group(session, "k-group", "ana")
    with transaction(sessions) as session:
        judge(
            session,
            "k-group",
            VerdictInput("accept"),
            profile,
            (ViewVerdict(views[1], VerdictInput("reject")),),
        )
    with sessions() as session:
        assert sorted(last_group_decisions(session, "k-group")) == ["accept", "accept", "reject"]
        assert last_group_decisions(session, "another-key") == []


def test_items_and_verdicts_are_written_when_added_and_a_reopened_item_is_held_by_nobody(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    photos = DirectoryPhotoStore(tmp_path / "photos")
    fields: dict[str, Any] = {"priority": 21, "uncertainty": 0.25, "suggestion": None}
    with transaction(sessions) as session:
        sample = add_sample(session, photos, key="k-added")
        keyed = add_item(
            session,
            source=ReviewSource.CHECK,
            reasons=[{"name": "instruction"}],
            sample_id=sample.id,
            recommendation_id=None,
            group_key="k-added",
            round_=1,
            **fields,
        )
        live = add_item(
            session,
            source=ReviewSource.LIVE,
            reasons=[],
            sample_id=None,
            recommendation_id=add_recommendation(session, photos, seed=5).id,
            group_key=None,
            round_=0,
            **fields,
        )
        assert keyed.created_at is not None and live.created_at is not None  # written already
        verdict = add_verdict(
            session,
            item_id=keyed.id,
            sample_id=sample.id,
            reviewer="ana",
            decision=Decision.ACCEPT,
            parameters=None,
            instruction=None,
            feedback=[{"criterion": "parameters", "note": "fine"}],
            revision_id=None,
        )
        assert verdict.created_at is not None
    with transaction(sessions) as session:
        queue.claim(session, live.id, "ana")
        reopen_item(session, reread_item(session, live.id))
    with sessions() as session:
        assert (keyed.group_key, keyed.status, keyed.round) == ("k-added", "open", 1)
        assert live.group_key == live.id  # no key: reviewed on its own
        reopened = get_item(session, live.id)
        assert (reopened.status, reopened.claimed_by, reopened.lease_expires_at) == (
            "open",
            None,
            None,
        )
        found = last_verdict(session, keyed.id)
        assert found is not None and found[0].id == verdict.id
        assert found[1] is not None and found[1].id == sample.id
        assert found[0].feedback == [{"criterion": "parameters", "note": "fine"}]
