"""``gcs-planner mission``, ``upload`` and ``mock-autopilot``."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from gcs_planner.errors import MissionError


def register(subparsers: Any) -> None:
    mission = subparsers.add_parser(
        "mission", help="write a result's mission as items JSON, .plan, WPL, GeoJSON or KML",
        description="Build the MAVLink mission of a planning result (SPEC §4) and export it.")
    mission.add_argument("result", metavar="RESULT.json")
    mission.add_argument("--format", default="items",
                         choices=("items", "qgc", "wpl", "geojson", "kml"))
    mission.add_argument("-o", "--output", metavar="FILE", help="write here instead of stdout")
    _choices(mission)
    mission.set_defaults(handler=run_mission)

    upload = subparsers.add_parser(
        "upload", help="upload a result's mission to an autopilot over MAVLink",
        description="Upload a result's mission (SPEC §5). Exit 0 only after MAV_MISSION_ACCEPTED "
                    "(and, with --verify, a matching read-back). A result that is not flyable "
                    "(SPEC §3), or whose scenario gives no geo origin, is refused unless "
                    "--force: exit 3 with the reason.")
    upload.add_argument("result", metavar="RESULT.json")
    upload.add_argument("--endpoint", required=True, metavar="URL",
                        help="udpout:HOST:PORT, udpin:HOST:PORT, tcp:HOST:PORT, udp:HOST:PORT, "
                             "or a serial device /dev/ttyUSB0:57600 (a telemetry radio)")
    upload.add_argument("--verify", action="store_true", help="read back and compare")
    _choices(upload)
    upload.add_argument("--on-failure", choices=("restore", "clear", "leave"),
                        default="restore",
                        help="what a vehicle left with part of the new mission gets: its "
                             "previous mission back (default), an empty one, or nothing")
    upload.add_argument("--max-home-distance-m", type=float, default=None, metavar="M",
                        help="refuse when the vehicle's home is farther than this from the "
                             "planned start (default 25)")
    upload.add_argument("--force-home", action="store_true",
                        help="upload even when the vehicle's home is far from the planned start")
    upload.add_argument("--timeout-s", type=float, default=None, metavar="S",
                        help="first resend timeout, before the round trip is measured "
                             "(default 0.5; then it follows the round trip)")
    upload.add_argument("--stall-timeout-s", type=float, default=None, metavar="S",
                        help="give up when the vehicle makes no progress this long (default 10)")
    upload.add_argument("--deadline-s", type=float, default=None, metavar="S",
                        help="give up when a transfer takes longer (default 30 + 2 per item)")
    upload.add_argument("--target-system", type=int, default=None, metavar="ID",
                        help="vehicle system id (default: from its first heartbeat)")
    upload.add_argument("--target-component", type=int, default=None, metavar="ID")
    upload.add_argument("--force", action="store_true",
                        help="upload even a result that is not flyable (said on stderr)")
    upload.set_defaults(handler=run_upload)

    mock = subparsers.add_parser(
        "mock-autopilot", help="run a loopback mock autopilot (ArduPilot or PX4 flavour)",
        description="A mock vehicle speaking the mission protocol, with fault injection.")
    mock.add_argument("--listen", default="udpin:127.0.0.1:14550", metavar="URL")
    mock.add_argument("--flavour", "--flavor", choices=("ardupilot", "px4"), default="ardupilot")
    mock.add_argument("--loss", type=float, default=0.0, help="drop probability, each way")
    mock.add_argument("--loss-in", type=float, default=None, help="... of messages to the mock")
    mock.add_argument("--loss-out", type=float, default=None, help="... of messages it sends")
    mock.add_argument("--duplicate", type=float, default=0.0, help="duplicate probability")
    mock.add_argument("--reorder", type=float, default=0.0, help="reorder probability")
    mock.add_argument("--delay-s", type=float, default=0.0, help="added latency each way")
    mock.add_argument("--result", default=None, metavar="NAME",
                      help="answer with this MAV_MISSION_RESULT (e.g. DENIED, NO_SPACE)")
    mock.add_argument("--result-seq", type=int, default=None, metavar="SEQ",
                      help="... at this upload item (default: at the MISSION_COUNT)")
    mock.add_argument("--result-times", type=int, default=None, metavar="N",
                      help="... for the first N uploads that reach it (default: every one)")
    mock.add_argument("--home", default=None, metavar="LAT,LON,ALT",
                      help="where the vehicle stands (default: no GPS fix, no home)")
    mock.add_argument("--seed", type=int, default=None)
    mock.add_argument("--duration-s", type=float, default=None, help="stop after this long")
    mock.set_defaults(handler=run_mock_autopilot)


def _choices(parser: Any) -> None:
    """The mission settings chosen at export or upload time (the scenario's by default)."""
    parser.add_argument("--autopilot", choices=("ardupilot", "px4"), default=None,
                        help="mission flavour (default: the scenario's mission.autopilot)")
    parser.add_argument("--altitude-frame", choices=("amsl", "relative", "terrain"),
                        default=None, help="default: the scenario's mission.altitude_frame")
    parser.add_argument("--end", choices=("rtl", "land", "none"), default=None,
                        help="what the mission ends with (default: the scenario's mission.end)")


def _chosen(args: argparse.Namespace) -> dict[str, str | None]:
    return {"autopilot": args.autopilot, "altitude_frame": args.altitude_frame,
            "end": args.end}


def _write(text: str, output: str | None) -> None:
    if output is None:
        sys.stdout.write(text if text.endswith("\n") else text + "\n")
        return
    try:
        Path(output).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise MissionError(f"cannot write {output}: {exc.strerror}") from None


def run_mission(args: argparse.Namespace) -> int:
    from gcs_planner.flyability import annotate_export, upload_refusal
    from gcs_planner.mission import build_mission, export_mission
    from gcs_planner.result import load_result

    result = load_result(args.result)
    mission = build_mission(result, **_chosen(args))
    reasons = upload_refusal(result)  # exported all the same, but said
    for reason in reasons:
        print(f"gcs-planner mission: warning: {reason}", file=sys.stderr)
    if reasons:
        print("gcs-planner mission: warning: this mission is not for flight: `gcs-planner "
              "upload` refuses it without --force", file=sys.stderr)
    _write(annotate_export(export_mission(mission, args.format), args.format, reasons),
           args.output)
    return 0


class _ProgressLine:
    """``upload 12/25`` redrawn in place on a terminal; nothing otherwise."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.enabled = stream.isatty()
        self.dirty = False

    def __call__(self, progress: Any) -> None:
        if not self.enabled:
            return
        self.stream.write(f"\r{progress.operation} {progress.done}/{progress.total} "
                          f"({progress.step})\x1b[K")
        self.stream.flush()
        self.dirty = True

    def end(self) -> None:
        if self.dirty:
            self.stream.write("\r\x1b[K")
            self.stream.flush()


def run_upload(args: argparse.Namespace) -> int:
    from gcs_planner.errors import NotFlyable
    from gcs_planner.flyability import EXIT_NOT_FLYABLE, check_upload
    from gcs_planner.mavlink import upload_mission
    from gcs_planner.mission import build_mission
    from gcs_planner.result import load_result

    for flag, value in (("--timeout-s", args.timeout_s), ("--stall-timeout-s",
                        args.stall_timeout_s), ("--deadline-s", args.deadline_s)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise MissionError(f"{flag}: must be a positive number of seconds, got {value}")
    if args.max_home_distance_m is not None and not (
            math.isfinite(args.max_home_distance_m) and args.max_home_distance_m >= 0):
        raise MissionError(f"--max-home-distance-m: must be a distance in metres, got "
                           f"{args.max_home_distance_m}")
    result = load_result(args.result)
    try:
        forced = check_upload(result, force=args.force)
    except NotFlyable as exc:
        more = f" (and {len(exc.reasons) - 1} more)" if len(exc.reasons) > 1 else ""
        print(f"gcs-planner upload: refused, not flyable: {exc.reasons[0]}{more}; --force "
              "uploads it anyway", file=sys.stderr)
        return EXIT_NOT_FLYABLE
    for reason in forced:
        print(f"gcs-planner upload: warning: forced although {reason}", file=sys.stderr)
    mission = build_mission(result, **_chosen(args))
    line = _ProgressLine(sys.stderr)
    try:
        limit = {} if args.max_home_distance_m is None else {
            "max_home_distance_m": args.max_home_distance_m}
        outcome = upload_mission(args.endpoint, mission, verify=args.verify,
                                 on_failure=args.on_failure, **limit,
                                 force_home=args.force_home, timeout_s=args.timeout_s,
                                 stall_timeout_s=args.stall_timeout_s,
                                 deadline_s=args.deadline_s, progress=line,
                                 target_system=args.target_system,
                                 target_component=args.target_component)
    finally:
        line.end()
    checked = ", read-back verified" if outcome.verified else ""
    print(f"uploaded {outcome.item_count} items to system {outcome.target_system} component "
          f"{outcome.target_component}: {outcome.result}{checked} ({outcome.elapsed_s:.2f} s)"
          f"{' (forced: not flyable)' if forced else ''}")
    if outcome.home is not None:
        home_forced = " (forced)" if outcome.home.forced and not outcome.home.passed else ""
        print(f"home: {outcome.home.describe(mission.origin)}{home_forced}")
    return 0


def _home(text: str | None) -> Any:
    from gcs_planner.geo import GeoPoint

    if text is None:
        return None
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise MissionError(f"--home: must be LAT,LON,ALT (degrees, degrees, metres AMSL), got "
                           f"{text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
        raise MissionError(f"--home: {text!r} is not a position on Earth")
    return GeoPoint(lat, lon, alt)


def run_mock_autopilot(args: argparse.Namespace) -> int:
    from gcs_planner.mavlink import Faults, MockAutopilot

    try:
        faults = Faults(loss=args.loss, loss_in=args.loss_in, loss_out=args.loss_out,
                        duplicate=args.duplicate, reorder=args.reorder, delay_s=args.delay_s,
                        result=args.result, result_seq=args.result_seq,
                        result_times=args.result_times, seed=args.seed)
    except ValueError as exc:
        raise MissionError(f"mock-autopilot: {exc}") from None
    mock = MockAutopilot(args.listen, flavour=args.flavour, faults=faults, home=_home(args.home))
    with mock:
        print(f"mock {args.flavour} autopilot on {args.listen} (system {mock.system}, component "
              f"{mock.component}); Ctrl-C stops it", file=sys.stderr, flush=True)
        deadline = math.inf if args.duration_s is None else time.monotonic() + args.duration_s
        try:
            while time.monotonic() < deadline:
                time.sleep(min(0.2, max(0.0, deadline - time.monotonic())))
        except KeyboardInterrupt:
            pass
    print(f"mock autopilot stopped; it holds {len(mock.mission())} mission items",
          file=sys.stderr)
    return 0
