"""The review page end to end in headless Chromium against a real uvicorn server."""

from __future__ import annotations

import pytest
from selenium.common.exceptions import WebDriverException
from selenium.webdriver.common.by import By
from selenium.webdriver.remote.webdriver import WebDriver
from selenium.webdriver.support.expected_conditions import staleness_of
from selenium.webdriver.support.select import Select
from selenium.webdriver.support.ui import WebDriverWait

from scanhd.profile import SensorProfile
from tests.app.web.conftest import LiveServer, review_item_of

pytestmark = pytest.mark.slow


def follow(browser: WebDriver, by: str, selector: str) -> None:
    """Click a link or submit button and wait until the next page has replaced this one."""
    page = browser.find_element(By.TAG_NAME, "html")
    browser.find_element(by, selector).click()
    # While the old document is torn down Chromium may answer "node does not belong to the
    # document" instead of "stale element"; polling on reaches the stale answer.
    WebDriverWait(browser, 10, ignored_exceptions=(WebDriverException,)).until(staleness_of(page))


def policy_violations(browser: WebDriver) -> list[str]:
    """What the Content-Security-Policy blocked since the last call (Chromium's console)."""
    entries = browser.get_log("browser")  # type: ignore[no-untyped-call]
    return [entry["message"] for entry in entries if entry.get("source") == "security"]


def sign_in(browser: WebDriver, live: LiveServer) -> None:
    browser.get(f"{live.url}/review/sign-in")
    browser.find_element(By.ID, "api-key").send_keys(live.keys["reviewer"])
    follow(browser, By.ID, "sign-in")


def queued_ids(browser: WebDriver) -> list[str]:
    rows = browser.find_elements(By.CSS_SELECTOR, "#queue tbody tr")
    return [str(row.get_attribute("data-item-id")) for row in rows]


def test_a_reviewer_claims_and_revises_an_item_and_it_leaves_the_queue(
    live_server: LiveServer, browser: WebDriver, profile: SensorProfile
) -> None:
    sample_id = live_server.sample_ids[0]
    with live_server.client() as client:
        item = review_item_of(client, live_server.keys["reviewer"], sample_id)
    used = item["sample"]["parameters"]
    # The revise form starts on the refiner's suggestion (for a saturated scan a shorter
    # exposure and less light, where the advice has room for them), the reviewer then picks an
    # exposure of their own.
    start = {**used, **((item["suggestion"] or {}).get("parameters") or {})}
    exposure = next(
        level for level in profile.spec("exposure_time").levels if level != used["exposure_time"]
    )

    sign_in(browser, live_server)
    assert browser.current_url == f"{live_server.url}/review"
    assert item["id"] in queued_ids(browser)
    priorities = [
        int(cell.text)
        for cell in browser.find_elements(By.CSS_SELECTOR, "#queue td.num:nth-child(3)")
    ]
    assert priorities == sorted(priorities, reverse=True)

    follow(browser, By.CSS_SELECTOR, f'tr[data-item-id="{item["id"]}"] a')
    assert browser.find_element(By.ID, "instruction").text == item["sample"]["instruction"]
    assert "the scan came out saturated" in browser.find_element(By.ID, "reasons").text
    photo = browser.find_element(By.CSS_SELECTOR, ".photo img")
    assert browser.execute_script("return arguments[0].naturalWidth", photo) == 640

    follow(browser, By.ID, "claim")
    assert browser.find_elements(By.ID, "release")
    Select(browser.find_element(By.ID, "revise-exposure_time")).select_by_value(str(exposure))
    Select(browser.find_element(By.ID, "revise-criterion")).select_by_value("parameters")
    browser.find_element(By.ID, "revise-note").send_keys("saturated: expose shorter")
    follow(browser, By.ID, "revise")

    assert browser.current_url == f"{live_server.url}/review?decided={item['id']}"
    assert "Recorded revise" in browser.find_element(By.ID, "notice").text
    assert not browser.find_elements(By.CSS_SELECTOR, f'[data-item-id="{item["id"]}"]')
    assert len(queued_ids(browser)) >= 2  # the other saturated scans still wait

    reviewer = {"X-API-Key": live_server.keys["reviewer"]}
    with live_server.client() as client:
        original = client.get(f"/v1/samples/{sample_id}", headers=reviewer).json()
        revisions = client.get("/v1/samples", params={"provenance": "review"}, headers=reviewer)
    (revision,) = [row for row in revisions.json()["data"] if row["revises"] == sample_id]
    assert original["status"] == "rejected"
    assert original["history"][-1]["reason"] == f"revised as {revision['id']}"
    assert revision["parameters"] == {**start, "exposure_time": exposure}
    assert revision["instruction"] == item["sample"]["instruction"]
    with live_server.client() as client:
        history = client.get(f"/v1/samples/{revision['id']}", headers=reviewer).json()["history"]
    assert (history[0]["action"], history[0]["actor"]) == ("revised", "reviewer")
    assert (
        history[0]["reason"] == "review revise by reviewer (parameters: saturated: expose shorter)"
    )
    assert policy_violations(browser) == []


def test_the_api_docs_render_from_the_service_within_their_policy(
    live_server: LiveServer, browser: WebDriver
) -> None:
    policy_violations(browser)
    browser.get(f"{live_server.url}/docs")
    WebDriverWait(browser, 30).until(
        lambda page: "/v1/recommend" in page.find_element(By.ID, "swagger-ui").text
    )
    assert browser.find_element(By.CSS_SELECTOR, ".info .title").text.startswith("ScanHD")
    operation = browser.find_element(By.ID, "operations-recommend-recommend_v1_recommend_post")
    operation.find_element(By.CSS_SELECTOR, ".opblock-summary").click()
    assert operation.find_element(By.CSS_SELECTOR, ".opblock-body")  # expanded, icons drawn
    assert policy_violations(browser) == []


def test_a_page_without_the_cookie_redirects_to_sign_in(
    live_server: LiveServer, browser: WebDriver
) -> None:
    sign_in(browser, live_server)
    assert browser.find_element(By.ID, "waiting-count")
    follow(browser, By.ID, "sign-out")
    assert browser.current_url == f"{live_server.url}/review/sign-in"

    for path in ("/review", f"/review/items/{live_server.sample_ids[1]}"):
        browser.delete_all_cookies()
        browser.get(f"{live_server.url}{path}")
        assert browser.current_url == f"{live_server.url}/review/sign-in"
        assert browser.find_element(By.ID, "api-key")
