"""Export the queue, annotate the tasks as Label Studio would, import the verdicts."""

from __future__ import annotations

import base64
import json
import re
from typing import Any

import pytest
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from flywheel.labelstudio.annotations import AnnotationFileError
from flywheel.store.models import ReviewItem, Sample, Verdict
from scanhd.profile import SensorProfile
from tests.flywheel.labelstudio.conftest import (
    LEVELS,
    PHOTOS_URL,
    Queue,
    annotated,
    choice,
    export,
    run_import,
    snapshot,
    text,
)
from tests.flywheel.store.conftest import ADVICE


def keep(task: dict[str, Any]) -> list[dict[str, Any]]:
    """The annotation result a reviewer submits without changing the pre-filled prediction."""
    return list(task["predictions"][0]["result"])


def changed(task: dict[str, Any], control: str, value: str) -> list[dict[str, Any]]:
    return [choice(control, value) if r["from_name"] == control else r for r in keep(task)]


def by_item(tasks: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {task["data"]["item_id"]: task for task in tasks}


def test_export_lists_open_items_in_queue_order_with_their_levels(
    sessions: sessionmaker[Session], profile: SensorProfile, review_queue: Queue
) -> None:
    tasks = export(sessions, profile, review_queue.photos)
    # Failing checks (priority 20 + reasons) come before the live doubt (10), the more
    # uncertain first.
    assert [t["data"]["item_id"] for t in tasks] == [
        review_queue.doubtful,
        review_queue.checked,
        review_queue.live,
    ]
    first, _, live = tasks
    url, query = first["data"]["photo"].split("?")
    assert url == f"{PHOTOS_URL}/v1/samples/{first['data']['sample_id']}/photo"
    assert re.fullmatch(r"expires=\d+&signature=[0-9a-f]{64}", query)
    assert first["data"]["reasons"][0]["reason"] == "slots differ"
    assert "instruction: slots differ" in first["data"]["checks"]
    prediction = first["predictions"][0]
    assert first["data"]["prediction_source"] == "import label"
    assert prediction["score"] == pytest.approx(0.1)
    assert {r["from_name"]: r["value"]["choices"] for r in prediction["result"]} == {
        name: [str(level)] for name, level in LEVELS.items()
    }
    # A live item shows the model's recommendation, scored by its similarities; its photo
    # has no sample URL, so it is inline.
    assert live["data"]["sample_id"] is None
    assert live["data"]["photo"].startswith("data:image/jpeg;base64,")
    assert live["data"]["prediction_source"] == "v1"
    assert live["predictions"][0]["score"] == pytest.approx(0.5)
    assert {r["from_name"]: r["value"]["choices"][0] for r in live["predictions"][0]["result"]} == {
        name: str(level) for name, level in ADVICE.items()
    }


def test_every_task_of_an_export_has_the_active_model_version_and_the_export_id(
    sessions: sessionmaker[Session], profile: SensorProfile, review_queue: Queue
) -> None:
    # Label Studio pre-fills only the predictions of the project's one model version.
    first, second = (
        export(sessions, profile, review_queue.photos),
        export(sessions, profile, review_queue.photos),
    )
    assert {p["model_version"] for task in first for p in task["predictions"]} == {"v1"}
    assert {t["data"]["prediction_source"] for t in first} == {"import label", "v1"}
    [first_id], [second_id] = (
        {task["data"]["export_id"] for task in tasks} for tasks in (first, second)
    )
    assert first_id != second_id


def test_embedded_photos_are_the_stored_bytes(
    sessions: sessionmaker[Session], profile: SensorProfile, review_queue: Queue
) -> None:
    task = export(sessions, profile, review_queue.photos, embed=True)[0]
    header, payload = task["data"]["photo"].split(",", 1)
    assert header == "data:image/png;base64"
    with sessions() as session:
        sample = session.get(Sample, task["data"]["sample_id"])
        assert sample is not None
        stored, _ = review_queue.photos.read(session, sample.photo_sha256)
    assert base64.b64decode(payload) == stored


def test_round_trip_gives_the_verdicts_and_sample_statuses(
    sessions: sessionmaker[Session], profile: SensorProfile, review_queue: Queue
) -> None:
    tasks = by_item(export(sessions, profile, review_queue.photos))
    doubtful, checked, live = (
        tasks[review_queue.doubtful],
        tasks[review_queue.checked],
        tasks[review_queue.live],
    )
    revised = annotated(
        doubtful,
        [
            *changed(doubtful, "exposure_time", "120"),
            choice("criterion", "parameters"),
            text("note", "too dark at 60 us"),
        ],
        completed_by={"id": 3, "email": "ann@plant.example"},
    )
    # The older annotation is superseded by the newer one, the cancelled one is ignored.
    accepted = annotated(checked, keep(checked))
    accepted["annotations"].insert(
        0,
        {
            **accepted["annotations"][0],
            "id": 0,
            "created_at": "2026-12-13T09:00:00Z",
            "result": [*keep(checked), choice("decision", "reject")],
        },
    )
    accepted["annotations"].append(
        {
            "id": 2,
            "completed_by": 8,
            "was_cancelled": True,
            "result": [choice("decision", "reject")],
            "created_at": "2026-12-15T09:00:00Z",
        }
    )
    rejected = annotated(live, [choice("decision", "reject"), choice("criterion", "appearance")])
    untouched = {**live, "data": {**live["data"], "item_id": "x" * 32}, "annotations": []}
    data = json.dumps([revised, accepted, rejected, untouched])

    summary = run_import(sessions, profile, data)

    assert dict(summary.decisions) == {"revise": 1, "accept": 1, "reject": 1}
    assert (summary.requeued, summary.skipped) == (0, 1)
    with sessions() as session:
        verdicts = {v.item_id: v for v in session.scalars(select(Verdict))}
        assert verdicts[review_queue.doubtful].reviewer == "labelstudio:ann@plant.example"
        assert verdicts[review_queue.doubtful].feedback == [
            {"criterion": "parameters", "note": "too dark at 60 us"}
        ]
        assert verdicts[review_queue.checked].reviewer == "labelstudio:7"
        assert verdicts[review_queue.live].feedback == [{"criterion": "appearance", "note": ""}]

        old = session.get(Sample, doubtful["data"]["sample_id"])
        revision = session.get(Sample, verdicts[review_queue.doubtful].revision_id)
        assert old is not None and old.status == "rejected"
        assert revision is not None and revision.revises == old.id
        assert revision.parameters == {**LEVELS, "exposure_time": 120}
        assert revision.status == "canonical"  # passes the service's checks

        kept = session.get(Sample, checked["data"]["sample_id"])
        assert kept is not None and kept.status == "canonical"
        labelled = session.get(Sample, verdicts[review_queue.live].sample_id)
        assert labelled is not None and labelled.status == "rejected"
        assert labelled.parameters == ADVICE
        statuses = {item.id: item.status for item in session.scalars(select(ReviewItem))}
    assert set(statuses.values()) == {"done"}


def test_a_corrected_instruction_is_a_revision(
    sessions: sessionmaker[Session], profile: SensorProfile, review_queue: Queue
) -> None:
    task = by_item(export(sessions, profile, review_queue.photos))[review_queue.checked]
    result = [*keep(task), text("corrected_instruction", "inspect the solder joints closely")]
    run_import(sessions, profile, json.dumps([annotated(task, result)]), reviewer="expert-2")
    with sessions() as session:
        verdict = session.scalars(select(Verdict)).one()
        assert (verdict.decision, verdict.reviewer) == ("revise", "expert-2")
        assert verdict.parameters is None
        revision = session.get(Sample, verdict.revision_id)
        assert revision is not None
        assert revision.instruction == "inspect the solder joints closely"
        assert revision.parameters == LEVELS


@pytest.mark.parametrize(
    "fault", ["not JSON", "no item id", "no export id", "level", "unknown item", "decided"]
)
def test_a_bad_file_names_the_task_and_imports_nothing(
    sessions: sessionmaker[Session], profile: SensorProfile, review_queue: Queue, fault: str
) -> None:
    tasks = by_item(export(sessions, profile, review_queue.photos))
    good = annotated(tasks[review_queue.checked], keep(tasks[review_queue.checked]))
    other = tasks[review_queue.doubtful]
    expected = {
        "level": "task #2, item {item}: parameter exposure_time: '100' is not a level",
        "unknown item": "task #2, item {item}: review item {item} does not exist",
        "decided": "task #2, item {item}: review item {item} is already decided",
        "no item id": "task #2: data.item_id is missing",
        "no export id": "task #2: data.export_id is missing",
        "not JSON": "task #2: not valid JSON",
    }[fault]
    if fault == "level":
        second = annotated(other, changed(other, "exposure_time", "100"))
    elif fault == "unknown item":
        second = annotated({**other, "data": {**other["data"], "item_id": "f" * 32}}, keep(other))
    elif fault == "decided":
        run_import(sessions, profile, json.dumps([annotated(other, keep(other))]))
        second = annotated(other, keep(other))
    elif fault == "no export id":
        data_without = {name: value for name, value in other["data"].items() if name != "export_id"}
        second = annotated({**other, "data": data_without}, keep(other))
    else:
        second = {"data": {"export_id": other["data"]["export_id"]}, "annotations": []}
    data = json.dumps([good, second])
    if fault == "not JSON":
        data = json.dumps([good])[:-1] + ', {"data": {"item_id": "abc", "photo": '  # cut off
    before = snapshot(sessions)

    with pytest.raises(AnnotationFileError) as error:
        run_import(sessions, profile, data)

    assert str(error.value).startswith(expected.format(item=second["data"].get("item_id")))
    assert snapshot(sessions) == before


def test_a_file_mixing_two_exports_is_refused_naming_both(
    sessions: sessionmaker[Session], profile: SensorProfile, review_queue: Queue
) -> None:
    # The same item exported twice may show different labels; neither export is the truth.
    older = by_item(export(sessions, profile, review_queue.photos))
    newer = by_item(export(sessions, profile, review_queue.photos))
    first, second = older[review_queue.checked], newer[review_queue.doubtful]
    data = json.dumps([annotated(first, keep(first)), annotated(second, keep(second))])
    before = snapshot(sessions)
    with pytest.raises(AnnotationFileError) as error:
        run_import(sessions, profile, data)
    message = str(error.value)
    assert first["data"]["export_id"] in message and second["data"]["export_id"] in message
    assert "task #2" in message
    assert snapshot(sessions) == before


def test_the_annotators_email_is_recorded_when_the_export_carries_it(
    sessions: sessionmaker[Session], profile: SensorProfile, review_queue: Queue
) -> None:
    # Label Studio's JSON export gives completed_by as the user id and names the user, with
    # the email, in created_username.
    tasks = by_item(export(sessions, profile, review_queue.photos))
    checked, doubtful = tasks[review_queue.checked], tasks[review_queue.doubtful]
    by_id = annotated(checked, keep(checked), created_username="Ann Lee ann@plant.example, 7")
    other_user = annotated(doubtful, keep(doubtful), created_username=" bob@plant.example, 9")
    run_import(sessions, profile, json.dumps([by_id, other_user]))
    with sessions() as session:
        reviewers = {v.item_id: v.reviewer for v in session.scalars(select(Verdict))}
    assert reviewers == {
        review_queue.checked: "labelstudio:ann@plant.example",
        review_queue.doubtful: "labelstudio:7",  # the name is of user 9, not of the author
    }


@pytest.mark.parametrize(
    ("result", "message"),
    [
        (
            [{"from_name": "gain", "to_name": "photo", "type": "choices", "value": {}}],
            "result 0: from_name 'gain' is not a control",
        ),
        ([choice("decision", "maybe")], "decision 'maybe' is not one of accept, revise, reject"),
        ([{**choice("exposure_time", "60"), "type": "labels"}], "expected type 'choices'"),
        (
            [
                choice("decision", "accept"),
                *[choice(n, str(v)) for n, v in LEVELS.items() if n != "light_intensity"],
                choice("light_intensity", "high"),
            ],
            "decision 'accept' but light_intensity changed",
        ),
        (
            [choice("decision", "revise"), *[choice(n, str(v)) for n, v in LEVELS.items()]],
            "decision 'revise' but nothing was corrected",
        ),
        ([choice("exposure_time", "60")], "no level chosen for sampling_frequency"),
    ],
)
def test_an_annotation_that_does_not_fit_the_config_is_refused(
    sessions: sessionmaker[Session],
    profile: SensorProfile,
    review_queue: Queue,
    result: list[dict[str, Any]],
    message: str,
) -> None:
    task = by_item(export(sessions, profile, review_queue.photos))[review_queue.checked]
    before = snapshot(sessions)
    with pytest.raises(AnnotationFileError, match=message):
        run_import(sessions, profile, json.dumps([annotated(task, result)]))
    assert snapshot(sessions) == before
