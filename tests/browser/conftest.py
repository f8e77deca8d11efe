"""Fixtures of the browser tests (helpers in page_helpers.py): one service per module with the
mock autopilot, one Chromium per module, a fresh context per test whose page records what it
does (page_helpers.Recorder)."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))  # for page_helpers
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "api"))  # for api_helpers

import pytest
from api_helpers import ServiceProcess
from page_helpers import (
    CHROMIUM,
    CHROMIUM_ARGS,
    DESKTOP,
    Recorder,
    mock_autopilot,
    start_service,
    stop_service,
)
from playwright.sync_api import Browser, Page, Playwright, sync_playwright


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory,
            request: pytest.FixtureRequest) -> Iterator[ServiceProcess]:
    """The module's service, with the settings of its ``SERVICE_SETTINGS`` (none by default)."""
    settings = getattr(request.module, "SERVICE_SETTINGS", {})
    started = start_service(tmp_path_factory.mktemp("page"), **settings)
    yield started
    stop_service(started)


@pytest.fixture
def vehicle(tmp_path: Path) -> Iterator[int]:
    """The UDP port of a fresh mock autopilot (no mission, no home yet)."""
    with mock_autopilot(tmp_path / "mock.log") as port:
        yield port


@pytest.fixture(scope="module")
def playwright() -> Iterator[Playwright]:
    with sync_playwright() as driver:
        yield driver


@pytest.fixture(scope="module")
def browser(playwright: Playwright) -> Iterator[Browser]:
    if CHROMIUM is None:
        pytest.skip("needs Debian's chromium (apt-get install chromium; .ci/run installs it)")
    launched = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
    yield launched
    launched.close()


@pytest.fixture
def recorder(service: ServiceProcess) -> Recorder:
    return Recorder(service.url)


@pytest.fixture
def page(browser: Browser, recorder: Recorder) -> Iterator[Page]:
    context = browser.new_context(viewport=DESKTOP, accept_downloads=True,
                                  service_workers="block")
    context.set_default_timeout(60_000)
    opened = context.new_page()
    recorder.attach(opened)
    yield opened
    context.close()
