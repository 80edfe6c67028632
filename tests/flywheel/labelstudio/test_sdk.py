"""The exported config and tasks, and the imported annotations, checked by Label Studio's SDK.

``label-studio-sdk`` is the ``labelstudio`` dependency group, in the development lock without
its opencv pin (which would hold numpy below 2.3); these tests run where it is installed
(``make install``) and are skipped elsewhere.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from flywheel.labelstudio.annotations import AnnotationFileError
from flywheel.labelstudio.config import labelling_config
from flywheel.store.models import Verdict
from scanhd.profile import SensorProfile
from tests.flywheel.labelstudio.conftest import Queue, export, run_import

label_interface = pytest.importorskip("label_studio_sdk.label_interface")
objects = pytest.importorskip("label_studio_sdk.label_interface.objects")
converter = pytest.importorskip("label_studio_sdk.converter")

# The SDK's own regions still call pydantic's deprecated .dict().
pytestmark = pytest.mark.filterwarnings("ignore:The `dict` method is deprecated")


@pytest.fixture(scope="module")
def interface(profile: SensorProfile) -> Any:
    parsed = label_interface.LabelInterface(labelling_config(profile))
    parsed.validate()  # raises on a config Label Studio refuses
    return parsed


def test_the_sdk_reads_one_choice_group_per_parameter(
    interface: Any, profile: SensorProfile
) -> None:
    for spec in profile.parameters:
        control = interface.get_control(spec.name)
        assert control.tag == "Choices" and control.to_name == ["photo"]
        assert control.labels == list(spec.keys)
    assert interface.get_control("decision").labels == ["accept", "revise", "reject"]
    assert interface.get_control("note").tag == "TextArea"
    assert {o.name for o in interface.objects} == {"photo", "instruction", "checks"}


def test_the_sdk_accepts_every_exported_task_and_prediction(
    sessions: sessionmaker[Session], profile: SensorProfile, review_queue: Queue, interface: Any
) -> None:
    tasks = export(sessions, profile, review_queue.photos)
    assert len(tasks) == 3
    for task in tasks:
        objects.TaskValue(**task)
        assert interface.validate_task({"data": task["data"]})
        for prediction in task["predictions"]:
            assert interface.validate_prediction(prediction, return_errors=True) == []
            assert len(prediction["result"]) == len(profile.parameters)


def test_annotations_built_with_the_sdk_import_as_its_converter_reads_them(
    sessions: sessionmaker[Session],
    profile: SensorProfile,
    review_queue: Queue,
    interface: Any,
    tmp_path: Path,
) -> None:
    tasks = {t["data"]["item_id"]: t for t in export(sessions, profile, review_queue.photos)}
    task = tasks[review_queue.doubtful]
    levels = {r["from_name"]: r["value"]["choices"][0] for r in task["predictions"][0]["result"]}
    levels["light_intensity"] = "high"

    def annotation(created_at: str, chosen: dict[str, str], **fields: object) -> dict[str, object]:
        result = [interface.get_control(n).label(v) for n, v in chosen.items()]
        result.append(interface.get_control("note").label(["glare on the pads"]))
        value = objects.AnnotationValue(completed_by=11, result=result, **fields).model_dump()
        assert interface.validate_annotation(value)
        return {**value, "id": len(created_at), "created_at": created_at}

    older = annotation("2026-12-14T08:00:00Z", {"decision": "reject"})
    newer = annotation("2026-12-14T09:00:00Z", levels)
    cancelled = annotation("2026-12-14T10:00:00Z", {"decision": "reject"}, was_cancelled=True)
    path = tmp_path / "export.json"
    path.write_text(json.dumps([{**task, "id": 41, "annotations": [older, newer, cancelled]}]))

    read = list(
        converter.Converter(labelling_config(profile), str(tmp_path)).iter_from_json_file(str(path))
    )
    assert read[0]["output"]["light_intensity"][0]["choices"] == ["high"]  # the SDK's latest

    run_import(sessions, profile, path.read_text())
    with sessions() as session:
        verdict = session.scalars(select(Verdict)).one()
    assert (verdict.decision, verdict.reviewer) == ("revise", "labelstudio:11")
    assert verdict.parameters is not None and verdict.parameters["light_intensity"] == "high"
    assert verdict.feedback == [{"criterion": "other", "note": "glare on the pads"}]


def test_a_level_the_sdk_refuses_is_refused_on_import(
    sessions: sessionmaker[Session], profile: SensorProfile, review_queue: Queue, interface: Any
) -> None:
    with pytest.raises(ValueError, match="not defined in labeling config"):
        interface.get_control("exposure_time").label("100")
    task = export(sessions, profile, review_queue.photos)[0]
    region = {**task["predictions"][0]["result"][2], "value": {"choices": ["100"]}}
    assert region["from_name"] == "exposure_time"
    assert not interface.validate_region(region)
    annotated = {**task, "annotations": [{"completed_by": 1, "result": [region]}]}
    with pytest.raises(AnnotationFileError, match="exposure_time: '100' is not a level"):
        run_import(sessions, profile, json.dumps([annotated]))
