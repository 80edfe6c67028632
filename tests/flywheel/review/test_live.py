"""The live review budget on a real database (SQLite file and PostgreSQL)."""

from __future__ import annotations

import threading
from collections import Counter
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from flywheel.review.live import WINDOW, triage
from flywheel.store import keys, versions
from flywheel.store.database import transaction
from flywheel.store.models import RecommendationRecord, ReviewItem
from flywheel.store.photo_directory import DirectoryPhotoStore
from tests.flywheel.store.conftest import ADVICE, manifest
from tests.flywheel.store.conftest import sessions as sessions  # the shared database fixture
from tests.photos import encoded

HOUR = datetime(2026, 12, 17, 9, tzinfo=UTC)


@dataclass
class Cells:
    """A key, a model version and two stored photos to hang flagged answers on."""

    sessions: sessionmaker[Session]
    key_id: int
    photos: list[str]

    def flag(
        self,
        at: datetime,
        uncertainty: float,
        *,
        cell: str | None = "cell-a",
        instruction: str = "check the solder joints up close",
        photo: int = 0,
    ) -> str:
        with transaction(self.sessions) as session:
            record = RecommendationRecord(
                created_at=at,
                api_key_id=self.key_id,
                cell_id=cell,
                photo_sha256=self.photos[photo],
                instruction=instruction,
                model_version="v1",
                parameters={
                    name: {"value": value, "scores": {str(value): 0.5}, "margin": 0.01}
                    for name, value in ADVICE.items()
                },
                review_recommended=True,
                review_uncertainty=uncertainty,
                review_triage="pending",
                latency_ms=3.0,
            )
            session.add(record)
            session.flush()
            return record.id

    def queued(self) -> dict[str, float]:
        """Uncertainty of each live item, by recommendation id."""
        with self.sessions() as session:
            items = session.scalars(select(ReviewItem).where(ReviewItem.source == "live"))
            return {str(item.recommendation_id): item.uncertainty for item in items}

    def decisions(self) -> dict[str, str | None]:
        with self.sessions() as session:
            rows = session.execute(
                select(RecommendationRecord.id, RecommendationRecord.review_triage)
            )
            return {answer_id: decision for answer_id, decision in rows}


@pytest.fixture
def cells(sessions: sessionmaker[Session], tmp_path: Path) -> Cells:
    photos = DirectoryPhotoStore(tmp_path / "photos")
    with transaction(sessions) as session:
        versions.add_version(session, b"artifact", manifest("v1"))
        key, _ = keys.create_key(session, "cell", "cell")
        stored = [photos.put(session, encoded("JPEG", seed=seed)) for seed in range(2)]
        return Cells(sessions, key.id, stored)


def run(cells: Cells, now: datetime, per_hour: int = 24) -> Counter[str]:
    return triage(cells.sessions, per_hour=per_hour, now=now, holder="test")


def test_an_answer_waits_until_its_window_has_closed(cells: Cells) -> None:
    answer = cells.flag(HOUR + timedelta(minutes=1), 0.5)
    assert run(cells, HOUR + timedelta(minutes=4, seconds=59)) == Counter()
    assert cells.decisions()[answer] == "pending" and cells.queued() == {}
    assert run(cells, HOUR + timedelta(minutes=5)) == Counter(queued=1)
    assert cells.decisions()[answer] == "queued"
    assert cells.queued() == {answer: pytest.approx(0.5)}


def test_a_burst_of_confident_answers_cannot_spend_the_hour(cells: Cells) -> None:
    burst = [
        cells.flag(HOUR + timedelta(seconds=i), 0.1 + 0.01 * i, instruction=f"part {i}")
        for i in range(10)
    ]
    late = [
        cells.flag(HOUR + timedelta(minutes=56), 0.8 + 0.01 * i, instruction=f"doubt {i}")
        for i in range(10)
    ]
    assert run(cells, HOUR + timedelta(hours=1)) == Counter(queued=12, budget=8)
    # The first window's share of 24 is 2, its two least certain; the rest carry over.
    assert set(cells.queued()) == {burst[9], burst[8], *late}


def test_an_hour_queues_at_most_its_budget_per_cell_least_certain_first(cells: Cells) -> None:
    windows: list[dict[str, float]] = []
    for window in range(12):
        windows.append({})
        for i in range(5):
            at = HOUR + timedelta(minutes=5 * window, seconds=i)
            value = ((window * 7 + i * 3) % 10) / 10 + 0.05
            windows[-1][cells.flag(at, value, instruction=f"w{window} p{i}")] = value
    other = [cells.flag(HOUR, 0.5, cell="cell-b", instruction=f"b {i}") for i in range(3)]
    unnamed = cells.flag(HOUR, 0.5, cell=None)
    next_hour = [
        cells.flag(HOUR + timedelta(hours=1), 0.5, instruction=f"next {i}") for i in range(3)
    ]
    decided = run(cells, HOUR + timedelta(hours=2))
    queued = cells.queued()
    assert decided == Counter(queued=24 + 2 + 1 + 2, budget=36 + 1 + 1)
    for uncertainty in windows:  # 24 shared evenly: each window's two least certain
        ranked = sorted(uncertainty, key=uncertainty.__getitem__, reverse=True)
        assert set(ranked[:2]) <= set(queued) and not set(ranked[2:]) & set(queued)
    assert len(set(other) & set(queued)) == 2 and unnamed in queued
    assert len(set(next_hour) & set(queued)) == 2


def test_one_item_per_photo_and_instruction(cells: Cells) -> None:
    first = cells.flag(HOUR, 0.3)
    doubtful = cells.flag(HOUR + timedelta(seconds=1), 0.6)
    later = cells.flag(HOUR + timedelta(minutes=7), 0.9, cell="cell-b")
    other_photo = cells.flag(HOUR, 0.2, photo=1)
    other_instruction = cells.flag(HOUR, 0.2, instruction="measure the holes")
    assert run(cells, HOUR + timedelta(hours=1), per_hour=120) == Counter(queued=3, duplicate=2)
    assert set(cells.queued()) == {doubtful, other_photo, other_instruction}
    assert cells.decisions()[first] == cells.decisions()[later] == "duplicate"


def test_two_runs_at_once_decide_each_answer_once(cells: Cells) -> None:
    answers = [cells.flag(HOUR, 0.5, instruction=f"part {i}") for i in range(6)]
    totals: list[Counter[str]] = []
    barrier = threading.Barrier(2)

    def one(holder: str) -> None:
        barrier.wait()
        totals.append(triage(cells.sessions, per_hour=24, now=HOUR + WINDOW, holder=holder))

    threads = [threading.Thread(target=one, args=(name,)) for name in ("a", "b")]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sum(totals, Counter()) == Counter(queued=2, budget=4)
    assert len(cells.queued()) == 2
    assert {cells.decisions()[answer] for answer in answers} == {"queued", "budget"}
