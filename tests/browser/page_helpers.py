"""Helpers of the browser tests of the operator's page: Playwright for Python driving Debian's
Chromium headless against the service, started on loopback (with the mock autopilot).

Every page a test opens records its console, its uncaught errors and every request it makes;
after the test, :meth:`Recorder.check` asserts that nothing went to a host but the service and
that the console holds no error but the notices Chromium itself logs for the HTTP errors the
test provoked on purpose (a 422 for an invalid scenario, a 409 for a refused upload), each
matched to such an answer in the request log.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "api"))  # the service helpers

from api_helpers import ROOT, ServiceProcess, free_port, service_env
from playwright.sync_api import Page

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium")
                                        else None)
#: Every browser test is skipped, with this one reason, only where Chromium is missing.
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="needs Debian's chromium (apt-get install chromium; .ci/run "
    "installs it)")

#: Chromium as this machine needs it: headless, as root, and kept off the closed network
#: (no background fetches of updates, sync or safe-browsing lists).
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--disable-extensions",
                 "--disable-default-apps", "--metrics-recording-only", "--mute-audio"]
#: What Chromium logs on the console for an HTTP error answer to a fetch.
NETWORK_NOTICE = re.compile(r"^Failed to load resource: the server responded with a status of "
                            r"(\d{3})")
DESKTOP = {"width": 1280, "height": 800}
#: a data-count of 3 or more
AT_LEAST_3 = re.compile(r"^([3-9]|[1-9][0-9]+)$")


@dataclass
class Recorder:
    """What a page did: console messages, uncaught errors, requests and error answers."""

    origin: str
    console: list[tuple[str, str]] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)
    failed: list[tuple[int, str]] = field(default_factory=list)
    allowed_hosts: set[str] = field(default_factory=set)

    def attach(self, page: Page) -> None:
        page.on("console", lambda m: self.console.append((m.type, m.text)))
        page.on("pageerror", lambda e: self.errors.append(str(e)))
        page.on("request", lambda r: self.requests.append(r.url))
        page.on("response", lambda r: self.failed.append((r.status, r.url))
                if r.status >= 400 else None)

    def foreign_requests(self) -> list[str]:
        """Requests to anywhere but the service (and the hosts a test allows)."""
        service = urlsplit(self.origin).netloc
        out = []
        for url in self.requests:
            parts = urlsplit(url)
            if parts.scheme in ("data", "blob"):
                continue
            if parts.netloc != service and parts.netloc not in self.allowed_hosts:
                out.append(url)
        return out

    def check(self, expected_statuses: tuple[int, ...] = ()) -> None:
        assert self.errors == [], self.errors
        assert self.foreign_requests() == []
        notices = []
        for kind, text in self.console:
            if kind not in ("error", "warning"):
                continue
            match = NETWORK_NOTICE.match(text)
            assert match is not None and int(match.group(1)) in expected_statuses, (kind, text)
            notices.append(int(match.group(1)))
        answered = [status for status, _ in self.failed]
        assert set(answered) <= set(expected_statuses), self.failed
        for status in set(notices):  # every notice stands for an answer the test provoked
            assert status in answered


def job_id(page: Page) -> str:
    match = re.search(r"job=([0-9a-f]+)", page.url)
    assert match is not None, page.url
    return match.group(1)


def api_job(service: Any, job: str) -> dict[str, Any]:
    with service.client() as http:
        doc: dict[str, Any] = http.get(f"/plan/{job}").json()
    return doc


def start_service(tmp: Path, *, workers: int = 2, **settings: Any) -> ServiceProcess:
    """The service on loopback: two workers, every generation's progress reported (paper-30
    plans its 100 generations in a fraction of a second on a fast machine); ``settings``
    replace these."""
    settings = {"upload_timeout_s": 3, "progress_interval_s": 0, "worker_nice": 0, **settings}
    return ServiceProcess(tmp / "jobs.sqlite3", log=tmp / "service.log",
                          args=("--workers", str(workers)), **settings).start(timeout=90)


@contextlib.contextmanager
def mock_autopilot(log: Path) -> Iterator[int]:
    """A fresh mock autopilot (ArduPilot flavour, as the service's own) on a loopback port:
    a vehicle that holds no mission and no home yet."""
    port = free_port(socket.SOCK_DGRAM)
    with log.open("ab") as out:
        process = subprocess.Popen(
            [sys.executable, "-m", "api.mock_autopilot", f"udpin:127.0.0.1:{port}", "ardupilot"],
            cwd=ROOT, env=service_env(), stdin=subprocess.DEVNULL, stdout=out,
            stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while b"listening" not in log.read_bytes():
            assert process.poll() is None, log.read_text()
            assert time.monotonic() < deadline, "the mock autopilot did not start"
            time.sleep(0.05)
        yield port
    finally:
        process.terminate()
        try:
            process.wait(10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(5)


def stop_service(service: ServiceProcess) -> None:
    service.stop()
    if service.process is not None:  # leave no worker behind, whatever happened
        with contextlib.suppress(ProcessLookupError):
            os.killpg(service.process.pid, signal.SIGKILL)


def open_page(page: Page, service: ServiceProcess, fragment: str = "") -> None:
    """The page, started (its config read, the scenario list loaded)."""
    page.goto(f"{service.url}/{fragment}")
    page.locator("body[data-ready='true']").wait_for()


def open_scenario(page: Page, service: ServiceProcess, name: str) -> None:
    """The page with a committed scenario open and its terrain drawn."""
    open_page(page, service, f"#scenario={name}")
    page.locator("#map[data-terrain]").wait_for()


def set_planner_fields(page: Page, values: dict[str, str]) -> None:
    """Type each planner setting (``generations``, ``population``, ...) into its form field."""
    for name, value in values.items():
        box = page.locator(f"input[data-pointer='/planner/{name}']")
        box.fill(value)
        box.press("Tab")
