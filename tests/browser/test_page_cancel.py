"""The operator's page cancels a long plan, which keeps its best path so far. In a module of its
own: its service reports progress at the default interval (0.1 s), as the page would see it in
use; the other page tests' service reports every generation, which a long plan at many
generations a second turns into more events than the page can draw while it is to be clicked."""

from __future__ import annotations

from typing import Any

import pytest
from page_helpers import (
    AT_LEAST_3,
    Recorder,
    api_job,
    job_id,
    needs_chromium,
    open_scenario,
    set_planner_fields,
)
from playwright.sync_api import Page, expect

pytestmark = [needs_chromium, pytest.mark.network, pytest.mark.slow]

#: A plan no machine finishes before the page cancels it: paper-60 with 200 paths plans the
#: default cap of 2000 generations in about 10 s here, this many in minutes.
LONG_GENERATIONS = 100_000
SERVICE_SETTINGS = {"max_generations": LONG_GENERATIONS, "progress_interval_s": 0.1, "workers": 1}


def test_a_long_plan_is_cancelled_from_the_page_and_keeps_its_best_path(
        page: Page, service: Any, recorder: Recorder) -> None:
    open_scenario(page, service, "paper-60")
    set_planner_fields(page, {"generations": str(LONG_GENERATIONS), "population": "200"})
    page.click("#plan-button")
    expect(page.locator("#progress-count")).to_have_attribute("data-count", AT_LEAST_3,
                                                               timeout=60_000)
    expect(page.locator("#cancel-button")).to_be_enabled()
    page.click("#cancel-button")
    expect(page.locator("body")).to_have_attribute("data-job", "done-cancelled",
                                                   timeout=60_000)
    doc = api_job(service, job_id(page))
    assert doc["status"] == "cancelled"
    assert doc["result"]["stopped_early"] is True
    assert doc["progress"]["generation"] < LONG_GENERATIONS
    expect(page.locator("#job-line")).to_contain_text("cancelled")
    expect(page.locator("#metrics-title")).to_have_text("Best path when stopped")
    expect(page.locator("#map")).to_have_attribute("data-path", "final")
    expect(page.locator("#cancel-button")).to_be_disabled()
    recorder.check()
