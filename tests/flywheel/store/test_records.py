from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import NotFoundError
from flywheel.store import records
from flywheel.store.database import transaction
from flywheel.store.models import (
    Feedback,
    RecommendationRecord,
    Sample,
    SampleEvent,
)
from flywheel.store.photo_directory import DirectoryPhotoStore
from flywheel.store.records import (
    FeedbackInput,
    find_recommendation_by_idempotency,
    get_recommendation,
    idempotency_key,
    record_feedback,
)
from flywheel.store.vocabulary import Outcome
from scanhd.errors import InvalidConfigurationError
from scanhd.profile import SensorProfile
from tests.flywheel.store.conftest import ADVICE, add_recommendation


def feedback_on(
    record: RecommendationRecord, *, client_id: str | None = None, **used: object
) -> FeedbackInput:
    return FeedbackInput(
        recommendation_id=record.id,
        parameters_used={**ADVICE, **used},
        outcome="saturated",
        note="too bright on the pads",
        client_feedback_id=client_id,
    )


def count(session: Session, model: type) -> int:
    return int(session.scalar(select(func.count()).select_from(model)) or 0)


def test_idempotency_keys_are_scoped_by_key_and_cell() -> None:
    assert idempotency_key(1, None, None) is None
    assert idempotency_key(1, "cell-7", None) is None
    keys = {
        idempotency_key(1, "cell-7", "job-1"),
        idempotency_key(1, "cell-8", "job-1"),
        idempotency_key(2, "cell-7", "job-1"),
        idempotency_key(1, None, "job-1"),
    }
    assert len(keys) == 4


def test_a_recommendation_is_found_by_its_idempotency_key(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    with transaction(sessions) as session:
        record = add_recommendation(session, DirectoryPhotoStore(tmp_path), cell_id="cell-7")
        record.idempotency_key = idempotency_key(record.api_key_id, "cell-7", "job-1")
    with sessions() as session:
        found = find_recommendation_by_idempotency(
            session, idempotency_key(record.api_key_id, "cell-7", "job-1")
        )
        assert found is not None and found.id == record.id
        other = idempotency_key(record.api_key_id, "cell-8", "job-1")
        assert find_recommendation_by_idempotency(session, other) is None
        assert find_recommendation_by_idempotency(session, None) is None


def test_an_answer_is_stored_once_per_idempotency_key(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    with transaction(sessions) as session:
        earlier = add_recommendation(session, DirectoryPhotoStore(tmp_path))
    key = idempotency_key(earlier.api_key_id, None, "job-1")

    def answer() -> RecommendationRecord:
        return RecommendationRecord(
            api_key_id=earlier.api_key_id,
            idempotency_key=key,
            photo_sha256=earlier.photo_sha256,
            instruction=earlier.instruction,
            model_version=earlier.model_version,
            parameters=earlier.parameters,
            review_recommended=False,
            latency_ms=4.0,
        )

    first = answer()
    with transaction(sessions) as session:
        records.add_recommendation(session, first)
    with pytest.raises(IntegrityError), transaction(sessions) as session:
        records.add_recommendation(session, answer())  # the same client request raced in
    with sessions() as session:
        found = find_recommendation_by_idempotency(session, key)
        assert found is not None and found.id == first.id and found.latency_ms == 4.0
        assert count(session, RecommendationRecord) == 2


def test_feedback_becomes_a_candidate_triplet_with_its_audit_row(
    sessions: sessionmaker[Session], recommendation: RecommendationRecord, profile: SensorProfile
) -> None:
    with transaction(sessions) as session:
        row, created = record_feedback(
            session,
            profile,
            feedback_on(recommendation, exposure_time=60, light_intensity="low"),
            key_id=recommendation.api_key_id,
            actor="cell-0",
        )
    assert created
    assert row.disagreements == ["exposure_time", "light_intensity"]
    with sessions() as session:
        sample = session.get(Sample, row.sample_id)
        assert sample is not None
        assert sample.status == "candidate"
        assert sample.provenance == "feedback"
        assert sample.instruction == recommendation.instruction
        assert sample.photo_sha256 == recommendation.photo_sha256
        assert sample.parameters == {**ADVICE, "exposure_time": 60, "light_intensity": "low"}
        events = session.scalars(select(SampleEvent).where(SampleEvent.sample_id == sample.id))
        (event,) = events.all()
        assert (event.actor, event.action) == ("cell-0", "created")
        assert event.changes["status"] == [None, "candidate"]
        assert recommendation.id in (event.reason or "")
        stored = get_recommendation(session, recommendation.id)
        assert [item.id for item in stored.feedback] == [row.id]
        assert stored.feedback[0].outcome == "saturated"


def test_feedback_that_follows_the_advice_has_no_disagreement(
    sessions: sessionmaker[Session], recommendation: RecommendationRecord, profile: SensorProfile
) -> None:
    with transaction(sessions) as session:
        row, _ = record_feedback(
            session,
            profile,
            feedback_on(recommendation),
            key_id=recommendation.api_key_id,
            actor="cell-0",
        )
    assert row.disagreements == []


def test_repeated_client_feedback_id_returns_the_first_row(
    sessions: sessionmaker[Session], recommendation: RecommendationRecord, profile: SensorProfile
) -> None:
    ids = []
    for exposure in (60, 240):
        with transaction(sessions) as session:
            row, created = record_feedback(
                session,
                profile,
                feedback_on(recommendation, client_id="fb-1", exposure_time=exposure),
                key_id=recommendation.api_key_id,
                actor="cell-0",
            )
            ids.append((row.id, created, row.parameters_used["exposure_time"]))
    assert ids[1] == (ids[0][0], False, 60)
    with sessions() as session:
        assert (count(session, Feedback), count(session, Sample)) == (1, 1)


@pytest.mark.parametrize(
    ("used", "field"),
    [
        ({"exposure_time": 90}, "exposure_time"),
        ({"light_intensity": "blinding"}, "light_intensity"),
        ({"laser_power": 3}, "laser_power"),
    ],
)
def test_out_of_profile_feedback_names_the_field_and_stores_nothing(
    sessions: sessionmaker[Session],
    recommendation: RecommendationRecord,
    profile: SensorProfile,
    used: dict[str, Any],
    field: str,
) -> None:
    with pytest.raises(InvalidConfigurationError) as caught, transaction(sessions) as session:
        record_feedback(
            session,
            profile,
            feedback_on(recommendation, **used),
            key_id=recommendation.api_key_id,
            actor="cell-0",
        )
    assert caught.value.field == field
    with sessions() as session:
        assert (count(session, Feedback), count(session, Sample), count(session, SampleEvent)) == (
            0,
            0,
            0,
        )


def test_a_missing_parameter_is_refused(
    sessions: sessionmaker[Session], recommendation: RecommendationRecord, profile: SensorProfile
) -> None:
    partial = {name: value for name, value in ADVICE.items() if name != "cmos_dynamic_range"}
    feedback = FeedbackInput(recommendation.id, partial, "ok", None, None)
    with pytest.raises(InvalidConfigurationError) as caught, transaction(sessions) as session:
        record_feedback(session, profile, feedback, key_id=recommendation.api_key_id, actor="c")
    assert caught.value.field == "cmos_dynamic_range"


def test_feedback_on_an_unknown_recommendation_is_not_found(
    sessions: sessionmaker[Session], recommendation: RecommendationRecord, profile: SensorProfile
) -> None:
    feedback = FeedbackInput("0" * 32, ADVICE, "ok", None, None)
    with pytest.raises(NotFoundError), transaction(sessions) as session:
        record_feedback(session, profile, feedback, key_id=recommendation.api_key_id, actor="c")
    with sessions() as session, pytest.raises(NotFoundError):
        get_recommendation(session, "0" * 32)


def test_every_outcome_of_the_contract_is_known() -> None:
    assert tuple(Outcome) == ("ok", "saturated", "clipped", "dropouts", "too_sparse", "other")
