"""The flywheel stats page and its JSON over the real app and database (both backends): figures
after verdicts given through the review API and a retrain, the charts' marks against them, a
reviewer session required, and an empty store."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import func, select

from flywheel.retraining import Retrainer
from flywheel.store.database import transaction
from flywheel.store.models import RetrainJob, ReviewItem, Sample
from scanhd.encoders.cache import EmbeddingCache
from scanhd.profile import SensorProfile
from tests.app.service.conftest import Artifact, Service, register, role_keys, running
from tests.app.web.conftest import queue_saturated_scan, review_item_of
from tests.canonical import add_canonical_samples, another_level

SVG = "{http://www.w3.org/2000/svg}"
CHARTS = ("queue", "verdicts", "alarms", "models", "retrains")


@pytest.fixture
def quiet_service(backend: str, tmp_path: Path, model: Artifact) -> Iterator[Service]:
    """A service that retrains only when the test says so."""
    register(backend, model, active=model.version)
    with running(backend, tmp_path / "data", role_keys(backend), retrain_after_samples=0) as up:
        yield up


def signed_in(service: Service) -> None:
    answer = service.client.post(
        "/review/sign-in", data={"api_key": service.keys["reviewer"]}, follow_redirects=False
    )
    assert answer.status_code == 303, answer.text


def charts(html: str) -> dict[str, ET.Element]:
    """The page's inline SVG charts by id, parsed as XML (which they must be)."""
    found = [ET.fromstring(svg) for svg in re.findall(r"<svg .*?</svg>", html, re.DOTALL)]
    return {str(chart.get("id")).removeprefix("chart-"): chart for chart in found}


def marks(chart: ET.Element, kind: str) -> list[dict[str, str]]:
    return [dict(mark.attrib) for mark in chart.iter(f"{SVG}{kind}") if "data-value" in mark.attrib]


def values(chart: ET.Element, kind: str) -> dict[tuple[str, str], float]:
    return {(m["data-series"], m["data-label"]): float(m["data-value"]) for m in marks(chart, kind)}


def table_rows(html: str, name: str) -> int:
    table = re.search(rf'<table class="list numbers" id="table-{name}">(.*?)</table>', html, re.S)
    assert table is not None, name
    return table.group(1).count("<tr>") - 1  # less the header row


def add_holdout_samples(service: Service, photos: list[Path], count: int) -> None:
    with transaction(service.state.sessions) as session:
        add_canonical_samples(
            session,
            service.state.photos,
            [path.read_bytes() for path in photos[:count]],
            split="holdout",
            key_prefix="held-",
        )


def test_the_figures_and_charts_follow_verdicts_and_a_retrain(
    quiet_service: Service, world_photos: list[Path], profile: SensorProfile
) -> None:
    service = quiet_service
    reviewer = service.headers("reviewer")
    items = [
        review_item_of(
            service.client,
            service.keys["reviewer"],
            queue_saturated_scan(service.client, service.keys["cell"], path.read_bytes()),
        )
        for path in world_photos[:3]
    ]
    decisions = ["accept", "reject", "revise"]
    for item, decision in zip(items, decisions, strict=True):
        assert service.client.post(f"/v1/review/{item['id']}/claim", headers=reviewer).is_success
        body: dict[str, Any] = {"decision": decision}
        if decision == "revise":
            parameters = dict(item["sample"]["parameters"])
            parameters["exposure_time"] = another_level(
                profile, "exposure_time", parameters["exposure_time"]
            )
            body["parameters"] = parameters
        answer = service.client.post(
            f"/v1/review/{item['id']}/verdict", headers=reviewer, json=body
        )
        assert answer.status_code == 200, answer.text
    add_holdout_samples(service, world_photos[3:], 2)
    state = service.state
    cache = EmbeddingCache(service.data_dir / "embeddings", state.encoder)
    job = Retrainer(state.sessions, state.encoder, state.profile, state.photos, cache=cache).run(
        "incremental", "test"
    )
    assert job.candidate_version is not None, job.report

    answer = service.client.get("/v1/review/stats", headers=reviewer)
    assert answer.status_code == 200, answer.text
    stats = answer.json()

    with service.session() as session:
        waiting = session.scalar(
            select(func.count()).select_from(ReviewItem).where(ReviewItem.status != "done")
        )
        corrections = session.scalar(
            select(func.count())
            .select_from(Sample)
            .where(
                Sample.revises.is_not(None), Sample.status == "canonical", Sample.split == "train"
            )
        )
        report = session.get(RetrainJob, job.id).report  # type: ignore[union-attr]
    given: Counter[str] = Counter()
    for point in stats["queue"]:
        given.update(point["verdicts"])
    assert given == Counter(decisions)
    assert stats["queue"][-1]["waiting"] == waiting
    # Every saturated scan was queued with its outcome; two of three verdicts changed the label.
    alarms = {alarm["criterion"]: alarm for alarm in stats["alarms"]}
    assert alarms["outcome"] == {
        "criterion": "outcome",
        "raised": 3,
        "decided": 3,
        "confirmed": 2,
        "agreement": 66.7,
    }
    raised: Counter[str] = Counter()
    for item in items:
        raised.update({reason["name"] for reason in item["reasons"]})
    for name, count in raised.items():
        assert alarms[name]["raised"] >= count
    # The registered model (scored as the parent) and the candidate, on the two held-out samples.
    holdout = report["holdout"]
    assert [(m["version"], m["holdout_samples"]) for m in stats["models"]] == [
        (job.parent_version, 2),
        (job.candidate_version, 2),
    ]
    parent_figures, candidate_figures = stats["models"]
    assert set(candidate_figures["exact"]) == set(profile.names)
    assert candidate_figures["exact"] == holdout["exact"]["candidate"]
    assert parent_figures["exact"] == holdout["exact"]["parent"]
    assert candidate_figures["average"] == pytest.approx(
        sum(candidate_figures["exact"].values()) / len(profile.names), abs=0.01
    )
    assert candidate_figures["active"] == job.promoted
    (retrain,) = stats["retrains"]
    assert (retrain["version"], retrain["kind"]) == (job.candidate_version, "full")
    assert retrain["learned"] == report["changes"]["learned"]
    assert retrain["corrections"] == corrections

    signed_in(service)
    assert 'href="/review/stats"' in service.client.get("/review").text
    page = service.client.get("/review/stats")
    assert page.status_code == 200
    assert "script-src" not in page.headers["content-security-policy"]
    assert "<script" not in page.text and "No data yet" not in page.text
    drawn = charts(page.text)
    assert set(drawn) == set(CHARTS)
    for name, chart in drawn.items():
        assert chart.find(f"{SVG}title") is not None and chart.get("role") == "img"
        legend = [g.get("data-series") for g in chart.iter(f"{SVG}g") if g.get("data-series")]
        assert legend, name
    queue_points = marks(drawn["queue"], "circle")
    assert [float(m["data-value"]) for m in queue_points] == [p["waiting"] for p in stats["queue"]]
    assert table_rows(page.text, "queue") == len(stats["queue"])
    verdict_bars = Counter()
    for (decision, _), count in values(drawn["verdicts"], "rect").items():
        verdict_bars[decision] += int(count)
    assert +verdict_bars == Counter(decisions)
    alarm_bars = values(drawn["alarms"], "rect")
    assert alarm_bars[("confirmed", "outcome")] == 2 and alarm_bars[("dismissed", "outcome")] == 1
    assert ("undecided", "outcome") not in alarm_bars  # a bar of nothing is not drawn
    assert {label for _, label in alarm_bars} == set(alarms)
    assert table_rows(page.text, "alarms") == len(alarms)
    # One dot per version for each parameter and the average, at the JSON's figures.
    exact_points = values(drawn["models"], "circle")
    assert len(exact_points) == 2 * (len(profile.names) + 1)
    for model_figures in stats["models"]:
        for name, share in model_figures["exact"].items():
            assert exact_points[(name, model_figures["version"])] == pytest.approx(share, abs=0.05)
    assert table_rows(page.text, "models") == 2
    retrain_bars = values(drawn["retrains"], "rect")
    assert retrain_bars.get(("corrections learned", retrain["version"]), 0) == corrections
    assert table_rows(page.text, "retrains") == 1


def test_an_empty_store_says_no_data_yet(quiet_service: Service) -> None:
    answer = quiet_service.client.get("/v1/review/stats", headers=quiet_service.headers("admin"))
    assert answer.status_code == 200, answer.text
    figures = answer.json()
    assert figures == {"step": "hour", "queue": [], "alarms": [], "models": [], "retrains": []}
    signed_in(quiet_service)
    page = quiet_service.client.get("/review/stats")
    assert page.status_code == 200
    assert page.text.count("No data yet.") == len(CHARTS)
    assert "<svg" not in page.text


def test_the_stats_need_a_reviewer(quiet_service: Service) -> None:
    client = quiet_service.client
    anonymous = client.get("/review/stats", follow_redirects=False)
    assert (anonymous.status_code, anonymous.headers["location"]) == (303, "/review/sign-in")
    assert client.get("/v1/review/stats").status_code == 401
    refused = client.get("/v1/review/stats", headers=quiet_service.headers("cell"))
    assert refused.status_code == 403
    assert refused.json()["error"]["code"] == "forbidden"
