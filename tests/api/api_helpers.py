"""Helpers for the service tests: free loopback ports, a service run as a subprocess, scenarios,
the TestClient."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import httpx

# its import-time StarletteDeprecationWarning (httpx2) is accepted by name in pyproject.toml
from fastapi.testclient import TestClient as TestClient  # re-exported for the tests

from api.records import FINAL_STATES
from gcs_planner.net import free_port as free_port  # re-exported for the tests

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
SCENARIOS = ROOT / "scenarios"


def small_scenario(name: str = "fake", **planner: Any) -> dict[str, Any]:
    """A tiny valid scenario; the fake planner reads its behaviour from the name."""
    return {
        "name": name, "bounds": {"x": [0, 10], "y": [0, 10]}, "terrain": {"kind": "flat"},
        "start": [0.5, 0.5], "goal": [9.5, 9.5],
        "missiles": [{"at": [5, 5], "radius": 0.5}], "radars": [{"at": [5, 5]}],
        "planner": {"waypoints": 5, "population": 4, "generations": 10, **planner},
    }


def paper(name: str) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((SCENARIOS / f"{name}.json").read_text())
    return doc


def wait_until(predicate: Any, timeout: float, interval: float = 0.05, what: str = "") -> Any:
    """Poll ``predicate`` until it returns something truthy; fail after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what or predicate}")
        time.sleep(interval)


def service_env(**settings: Any) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), str(ROOT), env.get("PYTHONPATH", "")])
    env["PYTHONUNBUFFERED"] = "1"
    for key, value in settings.items():
        env[f"GCS_{key.upper()}"] = str(value)
    return env


class ServiceProcess:
    """``gcs-planner serve`` (as ``python -m api``) in a subprocess on 127.0.0.1, a free port."""

    def __init__(self, store: Path | str, *, log: Path, args: tuple[str, ...] = (),
                 **settings: Any) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.store = store
        self.log_path = log
        self.args = args
        self.settings = settings
        self.process: subprocess.Popen[bytes] | None = None

    def start(self, timeout: float = 60.0) -> ServiceProcess:
        log = self.log_path.open("ab")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "api", "--port", str(self.port),
             "--store", str(self.store), *self.args],
            cwd=ROOT, env=service_env(**self.settings), stdout=log, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, start_new_session=True,
        )
        log.close()

        def healthy() -> bool:
            assert self.process is not None
            if self.process.poll() is not None:
                raise AssertionError(f"the service exited ({self.process.returncode}):\n"
                                     + self.log_path.read_text()[-3000:])
            with contextlib.suppress(httpx.HTTPError):
                return httpx.get(f"{self.url}/healthz", timeout=1.0).status_code == 200
            return False

        wait_until(healthy, timeout, 0.1, "the service to answer /healthz")
        return self

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=10.0)

    def kill(self) -> None:
        """SIGKILL, as a crash would."""
        assert self.process is not None
        self.process.kill()
        self.process.wait(10)

    def stop(self) -> None:
        if self.process is None or self.process.poll() is not None:
            return
        self.process.send_signal(signal.SIGTERM)
        try:
            self.process.wait(15)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(5)

    def children_gone(self) -> bool:
        """No process of the service's session is left (workers, mock autopilot)."""
        assert self.process is not None
        try:
            os.killpg(self.process.pid, 0)
        except ProcessLookupError:
            return True
        return False


def finished_upload(client: Any, started: Any, timeout: float = 60.0) -> dict[str, Any]:
    """Follow an upload that POST /plan/{id}/upload started (202) to its end (a liveness bound,
    not a timing assertion): the recorded outcome."""
    assert started.status_code == 202, started.text
    doc = started.json()
    url = f"/plan/{doc['job_id']}/uploads/{doc['id']}"
    assert started.headers["location"] == url

    def done() -> Any:
        status = client.get(url).json()
        return status if status["status"] != "running" else None
    final = wait_until(done, timeout, what=f"upload {doc['id']} to end")
    assert final["upload"]["id"] == doc["id"]
    return dict(final["upload"])


def submit_job(http: httpx.Client, scenario: dict[str, Any]) -> str:
    """POST the scenario to a service over HTTP; the job's id (202 or the test fails)."""
    response = http.post("/plan", json=scenario)
    assert response.status_code == 202, response.text
    job_id: str = response.json()["id"]
    return job_id


def job_status(http: httpx.Client, job_id: str) -> dict[str, Any]:
    response = http.get(f"/plan/{job_id}")
    assert response.status_code == 200, response.text
    doc: dict[str, Any] = response.json()
    return doc


def wait_for_job(http: httpx.Client, job_id: str, *statuses: str, timeout: float = 60
                ) -> dict[str, Any]:
    found: dict[str, Any] = wait_until(
        lambda: (doc := job_status(http, job_id))["status"] in statuses and doc,
        timeout, what=f"{job_id} to be {statuses}")
    return found


def planned(http: httpx.Client, scenario: dict[str, Any], timeout: float = 120.0
            ) -> dict[str, Any]:
    """``scenario`` submitted and followed to its end, which must be success: the job."""
    job = wait_for_job(http, submit_job(http, scenario), *FINAL_STATES, timeout=timeout)
    assert job["status"] == "succeeded", job
    return job


def read_job_events(url: str, job_id: str, seen: list[tuple[str, dict[str, Any]]],
                progressing: threading.Event) -> None:
    """Read the job's SSE stream to its end into ``seen``; set ``progressing`` at the second
    progress event."""
    with httpx.Client(base_url=url, timeout=httpx.Timeout(10.0, read=60.0)) as http, \
            http.stream("GET", f"/plan/{job_id}/events") as stream:
        assert stream.headers["content-type"].startswith("text/event-stream")
        for event in sse_events(stream.iter_lines()):
            seen.append(event)
            if sum(k == "progress" for k, _ in seen) >= 2:
                progressing.set()


def sse_events(lines: Iterable[str]) -> Iterator[tuple[str, dict[str, Any]]]:
    """The (event, data) pairs of a Server-Sent Events stream's lines, data parsed as JSON."""
    kind = ""
    for line in lines:
        if line.startswith("event: "):
            kind = line.removeprefix("event: ")
        elif line.startswith("data: "):
            yield kind, json.loads(line.removeprefix("data: "))
