"""End to end on loopback: ``gcs-planner serve --with-mock-autopilot`` (uvicorn, the real planner,
the mock autopilot, each its own process) driven by the curl scripts for paper-30."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest
from api_helpers import ROOT, free_port, paper, wait_until

from gcs_planner.mavlink import Faults, MockAutopilot
from gcs_planner.mission.items import MissionItem

pytestmark = [pytest.mark.network, pytest.mark.slow,
              pytest.mark.skipif(shutil.which("curl") is None, reason="needs curl")]

SCRIPTS = ROOT / "scripts" / "curl"


def run_script(service: Any, name: str, *args: str, check: bool = True
               ) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(
        [str(SCRIPTS / name), *args], env={**os.environ, "GCS_URL": service.url},
        capture_output=True, text=True, timeout=90, check=False,
    )
    if check:
        assert done.returncode == 0, f"{name} {args}: {done.returncode}\n{done.stdout}{done.stderr}"
    return done


def test_paper_30_is_planned_exported_and_uploaded_with_the_curl_scripts(
    service_factory: Any, tmp_path: Path,
) -> None:
    mock_port = free_port()
    service = service_factory(
        args=("--with-mock-autopilot", f"udpin:127.0.0.1:{mock_port}", "--workers", "1"),
        upload_timeout_s=3,  # a busy CI machine may be slow to answer the first heartbeat
    ).start(timeout=90)

    # paper-30 (no geo origin, the paper's model) plans successfully but is not flyable
    planned = run_script(service, "plan.sh", str(ROOT / "scenarios" / "paper-30.json"),
                         check=False)
    first, *summary = planned.stdout.splitlines()
    _, job_id, status = first.split()
    assert status == "succeeded"
    assert any(line.startswith("success   True") for line in summary), planned.stdout
    assert planned.returncode == 3, planned.stderr
    assert any(line.startswith("flyable   NO: ") for line in summary), planned.stdout
    assert "plan.sh: not flyable: " in planned.stderr
    assert "generation 100/100" in planned.stderr
    with service.client() as http:  # the script words the verdict as the service does
        reason = http.get(f"/plan/{job_id}").json()["unflyable_reason"]
    assert f"flyable   NO: {reason}" in summary
    assert f"plan.sh: not flyable: {reason}\n" in planned.stderr

    for fmt in ("items", "qgc", "wpl", "geojson", "kml"):
        out = tmp_path / f"mission.{fmt}"
        run_script(service, "mission.sh", job_id, fmt, str(out))
        text = out.read_text()
        if fmt in ("items", "qgc", "geojson"):
            json.loads(text)
        elif fmt == "wpl":
            assert text.startswith("QGC WPL 110")
        else:
            assert "<kml" in text
    assert len(json.loads((tmp_path / "mission.items").read_text())) == 14  # home, takeoff, 11, RTL

    unforced = run_script(service, "upload.sh", job_id, f"udpout:127.0.0.1:{mock_port}",
                          check=False)
    assert unforced.returncode == 3 and "refused, not flyable: " in unforced.stderr
    uploaded = run_script(service, "upload.sh", job_id, f"udpout:127.0.0.1:{mock_port}",
                          "--force")
    assert "succeeded: MAV_MISSION_ACCEPTED, 14 items, verified" in uploaded.stdout
    assert "forced although: " in uploaded.stdout

    refused = run_script(service, "upload.sh", job_id, f"udpout:10.255.0.1:{mock_port}",
                         "--force", check=False)
    assert refused.returncode == 1 and "HTTP 403" in refused.stderr

    with service.client() as http:
        (record,) = http.get(f"/plan/{job_id}/uploads").json()["uploads"]
        assert record["status"] == "succeeded" and record["verified"] is True
        assert record["ack"] == "MAV_MISSION_ACCEPTED" and record["items"] == 14
        assert record["forced"] is True and record["forced_reasons"]

        long_run = paper("paper-30")
        long_run["planner"]["generations"] = 2000
        job = http.post("/plan", json=long_run).json()["id"]
        wait_until(lambda: http.get(f"/plan/{job}").json()["status"] == "running", 30,
                   what="the long job to start")
    cancelled = run_script(service, "cancel.sh", job)
    assert cancelled.stdout.startswith(f"job {job} cancelled")

    # an upload that fails part-way: the vehicle gets its previous mission back, and says so
    previous = [MissionItem.from_dict(item)
                for item in json.loads((tmp_path / "mission.items").read_text())[:5]]
    with MockAutopilot(flavour="ardupilot",
                       faults=Faults(result="NO_SPACE", result_seq=3, result_times=1)) as mock:
        mock.set_mission(previous)
        failed = run_script(service, "upload.sh", job_id, mock.endpoint, "--force", check=False)
        held = mock.mission()
    assert failed.returncode == 1, failed.stdout + failed.stderr
    assert " failed: MAV_MISSION_NO_SPACE, 14 items, NOT verified" in failed.stdout
    error = next(line for line in failed.stdout.splitlines() if line.startswith("error: "))
    assert error.endswith("at item 3; the vehicle holds its previous mission again: its "
                          "previous mission (5 items) was restored")
    assert [item.command for item in held] == [item.command for item in previous]

    service.stop()
    wait_until(service.children_gone, 10, what="the workers and the mock autopilot to exit")
