"""The flywheel stats page in headless Chromium against a real uvicorn server: reached from the
queue's navigation, its charts drawn under the page's policy with nothing blocked."""

from __future__ import annotations

import pytest
from selenium.webdriver.common.by import By
from selenium.webdriver.remote.webdriver import WebDriver

from tests.app.web.conftest import LiveServer
from tests.app.web.test_browser import follow, policy_violations, sign_in

pytestmark = pytest.mark.slow


def test_the_stats_page_draws_its_charts_in_the_browser(
    live_server: LiveServer, browser: WebDriver
) -> None:
    sign_in(browser, live_server)
    policy_violations(browser)  # what came before this page
    follow(browser, By.ID, "nav-stats")
    assert browser.current_url == f"{live_server.url}/review/stats"
    # Three saturated scans wait: the queue and the alarms have figures, nothing was decided.
    charts = {
        str(chart.get_attribute("id")): chart
        for chart in browser.find_elements(By.CSS_SELECTOR, "svg.chart")
    }
    assert set(charts) == {"chart-queue", "chart-alarms"}
    for chart in charts.values():
        assert chart.size["width"] > 300 and chart.size["height"] > 100
    points = charts["chart-queue"].find_elements(By.CSS_SELECTOR, "circle.point")
    assert points[-1].get_attribute("data-value") == "3"
    waiting = [
        bar
        for bar in charts["chart-alarms"].find_elements(By.CSS_SELECTOR, "rect.bar")
        if bar.get_attribute("data-label") == "outcome"
    ]
    assert [bar.get_attribute("data-series") for bar in waiting] == ["undecided"]
    assert waiting[0].size["height"] > 10  # drawn, with its colour as an attribute
    assert waiting[0].value_of_css_property("fill") != "none"
    assert browser.find_element(By.ID, "table-alarms").is_displayed()
    assert browser.find_elements(By.XPATH, "//p[text()='No data yet.']")
    assert policy_violations(browser) == []
