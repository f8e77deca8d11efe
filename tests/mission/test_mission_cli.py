"""``gcs-planner mission``, ``upload`` and ``mock-autopilot``."""
# The hand-made results here are not flyable (SPEC §3: no geo origin, no clearance): these tests
# are about the transfer, so they upload with --force (tests/cli/test_upload_refusal.py is about
# the refusal).

from __future__ import annotations

import json
import socket
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from gcs_planner.cli import main
from gcs_planner.mavlink import Faults, MockAutopilot
from gcs_planner.mission import import_mission


@pytest.fixture
def result_file(tmp_path: Path, result_factory: Any) -> Any:
    def write(**mission: Any) -> str:
        path = tmp_path / "result.json"
        path.write_text(result_factory(**mission).to_json())
        return str(path)
    return write


def test_mission_items_go_to_stdout(result_file: Any, capsys: Any) -> None:
    assert main(["mission", result_file(), "--format", "items"]) == 0
    items = json.loads(capsys.readouterr().out)
    assert [item["command"] for item in items] == [16, 22, 16, 16, 16, 20]


@pytest.mark.parametrize("fmt", ["qgc", "wpl"])
def test_mission_writes_a_file_that_imports_back(result_file: Any, tmp_path: Path,
                                                 fmt: str) -> None:
    out = tmp_path / f"mission.{fmt}"
    assert main(["mission", result_file(), "--format", fmt, "-o", str(out)]) == 0
    assert len(import_mission(out.read_text(), fmt).items) == 6


def test_mission_geojson_and_kml(result_file: Any, capsys: Any) -> None:
    assert main(["mission", result_file(), "--format", "geojson"]) == 0
    assert json.loads(capsys.readouterr().out)["type"] == "FeatureCollection"
    assert main(["mission", result_file(), "--format", "kml"]) == 0
    assert "<kml" in capsys.readouterr().out


def test_a_bad_result_file_is_one_line_and_exit_1(tmp_path: Path, capsys: Any) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    assert main(["mission", str(bad)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("gcs-planner mission: error:") and err.count("\n") == 1


@pytest.mark.network
def test_upload_exits_0_after_an_accepted_and_verified_upload(result_file: Any,
                                                              capsys: Any) -> None:
    with MockAutopilot(flavour="ardupilot") as mock:
        code = main(["upload", "--force", result_file(), "--endpoint", mock.endpoint,
                     "--verify"])
    assert code == 0
    assert "MAV_MISSION_ACCEPTED, read-back verified" in capsys.readouterr().out


@pytest.mark.network
def test_upload_exits_non_zero_naming_an_injected_nack(result_file: Any, capsys: Any) -> None:
    with MockAutopilot(flavour="ardupilot", faults=Faults(result="DENIED", result_seq=2)) \
            as mock:
        code = main(["upload", "--force", result_file(), "--endpoint", mock.endpoint])
    assert code == 1
    assert "MAV_MISSION_DENIED" in capsys.readouterr().err


@pytest.mark.network
def test_upload_failing_part_way_exits_1_saying_the_vehicle_holds_its_previous_mission(
        result_file: Any, result_factory: Any, capsys: Any) -> None:
    from gcs_planner.mission import build_mission

    previous = build_mission(result_factory(end="land")).items
    with MockAutopilot(flavour="ardupilot",
                       faults=Faults(result="NO_SPACE", result_seq=3, result_times=1)) as mock:
        mock.set_mission(previous)
        code = main(["upload", "--force", result_file(), "--endpoint", mock.endpoint,
                     "--verify"])
        held = mock.mission()
    assert code == 1
    line = capsys.readouterr().err.strip().splitlines()[-1]   # after the --force warnings
    assert line.startswith("gcs-planner upload: error: the vehicle rejected the upload")
    assert "MAV_MISSION_NO_SPACE at item 3" in line
    assert line.endswith(f"the vehicle holds its previous mission again: its previous mission "
                         f"({len(previous)} items) was restored")
    assert [item.command for item in held] == [item.command for item in previous]


@pytest.mark.network
@pytest.mark.timeout(60)  # liveness only: the wait is measured on a fake clock in tests/mavlink
def test_upload_to_a_dead_endpoint_fails_after_the_stall_timeout_with_a_clear_message(
        result_file: Any, capsys: Any) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    code = main(["upload", "--force", result_file(), "--endpoint", f"udpout:127.0.0.1:{port}",
                 "--stall-timeout-s", "0.5"])
    assert code == 1
    assert f"no autopilot heartbeat on udpout:127.0.0.1:{port} within 0.5 s" in \
        capsys.readouterr().err


@pytest.mark.network
def test_upload_refuses_a_vehicle_far_from_the_start_unless_forced(result_file: Any,
                                                                   capsys: Any) -> None:
    from gcs_planner.geo import GeoPoint

    with MockAutopilot(flavour="ardupilot", home=GeoPoint(-35.363261, 149.16523, 584.0)) as mock:
        assert main(["upload", "--force", result_file(), "--endpoint", mock.endpoint]) == 1
        err = capsys.readouterr().err.splitlines()[-1]
        assert "m from the planned start" in err
        assert main(["upload", "--force", result_file(), "--endpoint", mock.endpoint,
                     "--force-home", "--verify"]) == 0
    assert "(forced)" in capsys.readouterr().out


def test_upload_rejects_a_bad_endpoint_and_bad_numbers(result_file: Any, capsys: Any) -> None:
    assert main(["upload", "--force", result_file(), "--endpoint", "nonsense"]) == 1
    assert "udpout:HOST:PORT" in capsys.readouterr().err
    for flag in ("--timeout-s", "--stall-timeout-s", "--deadline-s", "--max-home-distance-m"):
        assert main(["upload", "--force", result_file(), "--endpoint", "udpout:127.0.0.1:9",
                     flag, "-1"]) == 1
        assert flag in capsys.readouterr().err


@pytest.mark.network
def test_mock_autopilot_command_serves_an_upload(result_file: Any, capsys: Any) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    codes: list[int] = []
    thread = threading.Thread(target=lambda: codes.append(main(
        ["mock-autopilot", "--listen", f"udpin:127.0.0.1:{port}", "--flavour", "px4",
         "--duration-s", "2"])))
    thread.start()
    try:
        time.sleep(0.2)
        assert main(["upload", "--force", result_file(autopilot="px4"), "--endpoint",
                     f"udpout:127.0.0.1:{port}", "--verify"]) == 0
    finally:
        thread.join(timeout=5)
    assert codes == [0]
    assert "holds 5 mission items" in capsys.readouterr().err


def test_mission_takes_the_flavour_frame_and_end_at_export_time(result_file: Any,
                                                               capsys: Any) -> None:
    assert main(["mission", result_file(), "--autopilot", "px4", "--altitude-frame", "amsl",
                 "--end", "land"]) == 0
    items = json.loads(capsys.readouterr().out)
    assert [item["command"] for item in items] == [22, 16, 16, 16, 21]
    assert {item["frame"] for item in items} == {0}
