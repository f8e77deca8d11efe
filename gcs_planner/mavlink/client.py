"""The public calls: :func:`upload_mission`, :func:`download_mission`, :func:`clear_mission`,
each over its own connection, and :class:`MissionClient` for an already-open link.

An upload replaces what the vehicle holds, and on ArduPilot not atomically (MISSION_COUNT
truncates the stored mission, every item then replaces a slot). So :meth:`MissionClient.replace`
first checks that the vehicle stands where the mission starts, downloads the mission it holds,
uploads, reads back, and when anything fails part-way puts the previous mission back (or clears,
or leaves it, as asked) and says which the vehicle now holds.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Literal

from pymavlink.dialects.v20 import common as mavlink

from gcs_planner.errors import (
    HomeMismatch,
    MissionError,
    TransferError,
    TransferTimeout,
    VerifyMismatch,
)
from gcs_planner.geo import GeoPoint, from_e7, horizontal_distance_m, offset_m
from gcs_planner.mavlink.firmware import StorageModel, storage_model
from gcs_planner.mavlink.link import (
    GCS_COMPONENT,
    GCS_SYSTEM,
    Clock,
    Link,
    MonotonicClock,
    PymavlinkLink,
)
from gcs_planner.mavlink.transfer import (
    ClearOperation,
    DownloadOperation,
    Driver,
    ProgressCallback,
    RoundTripTimer,
    Target,
    TransferSettings,
    UploadOperation,
)
from gcs_planner.mavlink.wire import (
    AUTOPILOT_NAMES,
    GLOBAL_POSITION_INT_ID,
    HOME_POSITION_ID,
    MAV_MISSION_TYPE_ALL,
    gcs_heartbeat,
    request_message_command,
)
from gcs_planner.mission.items import (
    FIELDS,
    Mission,
    MissionItem,
    float32,
    same_float,
    validate_items,
)

#: HEARTBEAT.type values that are not vehicles (ground stations, gimbals, ADS-B, ...).
_NOT_VEHICLES = {int(mavlink.MAV_TYPE_GCS), int(mavlink.MAV_TYPE_GIMBAL),
                 int(mavlink.MAV_TYPE_ADSB), int(mavlink.MAV_TYPE_ONBOARD_CONTROLLER),
                 int(mavlink.MAV_TYPE_CAMERA)}
#: How far the vehicle's home may be from the planned start before an upload is refused.
MAX_HOME_DISTANCE_M = 25.0
#: What an upload that failed part-way leaves on the vehicle.
OnFailure = Literal["restore", "clear", "leave"]
ON_FAILURE = ("restore", "clear", "leave")


@dataclass(frozen=True)
class VehicleInfo:
    system: int
    component: int
    autopilot: int | None = None
    mav_type: int | None = None

    @property
    def flavour(self) -> str | None:
        """``"ardupilot"``, ``"px4"`` or None (another or unknown autopilot)."""
        return AUTOPILOT_NAMES.get(self.autopilot) if self.autopilot is not None else None


@dataclass(frozen=True)
class HomeCheck:
    """Where the vehicle said it was before the upload, against the mission's planned start.
    ``vehicle`` is None when it reported neither a home nor a position (no GPS fix yet)."""

    planned: GeoPoint
    vehicle: GeoPoint | None
    distance_m: float | None
    limit_m: float
    forced: bool = False

    @property
    def passed(self) -> bool:
        return self.distance_m is None or self.distance_m <= self.limit_m

    def describe(self, origin: GeoPoint | None = None) -> str:
        """Both positions in metres east/north of ``origin`` (the scenario's, else the planned
        start), with their latitude/longitude, and the distance."""
        if self.vehicle is None or self.distance_m is None:
            return "the vehicle reports no home or position yet (no GPS fix): not checked"
        reference = origin or self.planned
        where = "the scenario origin" if origin is not None else "the planned start"
        pe, pn = offset_m(reference, self.planned)
        ve, vn = offset_m(reference, self.vehicle)
        v, p = self.vehicle, self.planned
        return (f"the vehicle's home ({ve:.1f} m east, {vn:.1f} m north of {where}; "
                f"{v.lat:.7f}, {v.lon:.7f}) is {self.distance_m:.1f} m from the planned start "
                f"({pe:.1f} m east, {pn:.1f} m north; {p.lat:.7f}, {p.lon:.7f})")


@dataclass(frozen=True)
class UploadOutcome:
    """A successful upload: ``result`` is always ``"MAV_MISSION_ACCEPTED"``."""

    result: str
    verified: bool
    item_count: int
    target_system: int
    target_component: int
    vehicle: str | None
    elapsed_s: float
    resends: int
    restarts: int = 0
    round_trip_s: float | None = None
    home: HomeCheck | None = None
    previous_items: int | None = None


def _show(value: float | int) -> str:
    if isinstance(value, float):
        f = float32(value)
        return "NaN" if math.isnan(f) else f"{f:.9g}"
    return str(value)


def compare_items(sent: Sequence[MissionItem], got: Sequence[MissionItem], *,
                  flavour: str | None, home_tolerance_m: float | None = MAX_HOME_DISTANCE_M
                  ) -> list[str]:
    """Differences between an uploaded and a read-back mission ([] = the same), each naming
    the item, the field and both values.

    Every item is compared with what the firmware keeps of what was sent
    (:mod:`gcs_planner.mavlink.firmware`), as MAVLink carries it (float32, NaN == NaN);
    ``current`` is vehicle state and not compared. ArduPilot's seq 0 is the vehicle's home:
    compared by horizontal distance to the planned start (within ``home_tolerance_m``; None: not
    at all), and not while the vehicle has no home yet (0, 0)."""
    if len(sent) != len(got):
        return [f"the vehicle holds {len(got)} items, {len(sent)} were uploaded"]
    model: StorageModel = storage_model(flavour)
    out: list[str] = []
    for a, b in zip(sent, got, strict=True):
        if flavour == "ardupilot" and a.seq == 0 and a.mission_type == 0:
            if home_tolerance_m is None or (b.x, b.y) == (0, 0):
                continue
            planned = GeoPoint(from_e7(a.x), from_e7(a.y), a.z)
            home = GeoPoint(from_e7(b.x), from_e7(b.y), b.z)
            distance = horizontal_distance_m(planned, home)
            if distance > home_tolerance_m:
                out.append(f"item 0 (home): the vehicle's home {home.lat:.7f}, {home.lon:.7f} "
                           f"is {distance:.1f} m from the planned start {planned.lat:.7f}, "
                           f"{planned.lon:.7f}")
            continue
        expected = model.stored(a)
        diffs: list[str] = []
        for key in FIELDS:
            if key == "current":
                continue
            want, have = getattr(expected, key), getattr(b, key)
            if isinstance(want, float) or isinstance(have, float):
                if same_float(want, have):
                    continue
            elif want == have:
                continue
            sent_value = getattr(a, key)
            kept = "" if (same_float(sent_value, want) if isinstance(want, float)
                          else sent_value == want) else f" (sent {_show(sent_value)})"
            diffs.append(f"{key}: expected {_show(want)}{kept}, vehicle {_show(have)}")
        if diffs:
            out.append(f"item {a.seq} ({a.name}) " + "; ".join(diffs))
    return out


def _summary(differences: list[str]) -> str:
    more = f" (and {len(differences) - 1} more)" if len(differences) > 1 else ""
    return f"{differences[0]}{more}"


class MissionClient:
    """Mission transfers over one open link: ``connect`` (find the vehicle), then any number of
    ``upload``, ``download``, ``clear``, ``vehicle_home`` and ``replace``. The operations share
    one round-trip estimate, so each starts from what the last one measured."""

    def __init__(self, link: Link, *, clock: Clock | None = None,
                 settings: TransferSettings | None = None, target: Target | None = None,
                 heartbeat: bool = True, endpoint: str = "the link") -> None:
        self.link = link
        self.clock = clock or MonotonicClock()
        self.settings = settings or TransferSettings()
        self.rtt = RoundTripTimer(self.settings)
        self.target = target
        self.vehicle: VehicleInfo | None = (VehicleInfo(target.system, target.component)
                                            if target else None)
        self.endpoint = endpoint
        self.driver = Driver(link, self.clock, gcs_heartbeat if heartbeat else None)

    def connect(self, timeout_s: float | None = None) -> VehicleInfo:
        """Wait for the first autopilot HEARTBEAT (sending ours meanwhile) and take its ids as the
        target, unless a target was given. The wait is ``timeout_s``, by default the settings'
        ``stall_timeout_s``."""
        if self.vehicle is not None and self.vehicle.autopilot is not None:
            return self.vehicle
        if timeout_s is None:
            timeout_s = self.settings.stall_timeout_s
        beat_every = 0.5
        deadline = self.clock.now() + timeout_s
        next_beat = 0.0
        while True:
            now = self.clock.now()
            if now >= deadline:
                raise TransferTimeout(
                    f"no autopilot heartbeat on {self.endpoint} within {timeout_s:g} s: is the "
                    "vehicle (or mock) running and is the endpoint right?")
            if now >= next_beat:
                for _ in range(self.rtt.copies()):
                    self.link.send(gcs_heartbeat())
                next_beat = now + beat_every
            msg = self.link.recv(min(deadline, next_beat) - now)
            if msg is None or msg.get_type() != "HEARTBEAT":
                continue
            if int(msg.type) in _NOT_VEHICLES or int(msg.autopilot) == int(
                    mavlink.MAV_AUTOPILOT_INVALID):
                continue
            if self.target is not None and msg.get_srcSystem() != self.target.system:
                continue
            if self.target is None:
                self.target = Target(msg.get_srcSystem(), msg.get_srcComponent())
            self.vehicle = VehicleInfo(self.target.system, self.target.component,
                                       int(msg.autopilot), int(msg.type))
            return self.vehicle

    def _target(self) -> Target:
        if self.target is None:
            raise TransferTimeout("no vehicle: call connect() first")
        return self.target

    @property
    def flavour(self) -> str | None:
        return self.vehicle.flavour if self.vehicle is not None else None

    def vehicle_home(self, timeout_s: float | None = None, *,
                     position_fallback: bool = True) -> GeoPoint | None:
        """The vehicle's home (HOME_POSITION), else (``position_fallback``) its position
        (GLOBAL_POSITION_INT: ArduPilot reports a position a moment before it sets home), asked
        for with MAV_CMD_REQUEST_MESSAGE; None if it reports neither (no GPS fix yet).

        A vehicle without a home still acks the request (ArduPilot), so the wait ends after
        :data:`HOME_EMPTY_ROUNDS` rounds acked without the message, after :data:`HOME_ROUNDS`
        rounds of asking (one for an autopilot other than ArduPilot and PX4, which may not
        answer at all), each a resend timeout long or, once acked, a round trip, or after
        ``timeout_s`` (default: the stall timeout). The round trip of the first round's answer
        is a sample for the resend timer."""
        target = self._target()
        start = self.clock.now()
        deadline = start + (self.settings.stall_timeout_s if timeout_s is None else timeout_s)
        rounds_allowed = HOME_ROUNDS if self.flavour in WINDOWS else 1
        position: GeoPoint | None = None
        rounds = empty_rounds = 0
        asked_at, next_ask, acked = 0.0, start, False
        while True:
            now = self.clock.now()
            if now >= next_ask:
                empty_rounds += acked
                if (empty_rounds >= HOME_EMPTY_ROUNDS or rounds >= rounds_allowed
                        or now >= deadline):
                    return position if position_fallback else None
                rounds += 1
                for _ in range(self.rtt.copies()):
                    for message_id in (HOME_POSITION_ID, GLOBAL_POSITION_INT_ID):
                        self.link.send(request_message_command(target.system,
                                                               target.component, message_id))
                asked_at, acked = now, False
                next_ask = now + self.rtt.timeout()
            msg = self.link.recv(max(0.0, min(deadline, next_ask) - now))
            if msg is None or msg.get_srcSystem() != target.system:
                continue
            kind = msg.get_type()
            answer = kind in ("HOME_POSITION", "GLOBAL_POSITION_INT") or (
                kind == "COMMAND_ACK" and int(msg.command) == int(mavlink.MAV_CMD_REQUEST_MESSAGE))
            if answer and not acked:
                acked = True
                round_trip = self.clock.now() - asked_at
                if rounds == 1:   # an answer to a request sent once (Karn)
                    self.rtt.sample(round_trip)
                self.rtt.answered()
                # the message follows the ack at once; allow it one more round trip
                next_ask = min(next_ask, self.clock.now() + max(0.02, 2 * round_trip))
            if kind == "HOME_POSITION" and (msg.latitude or msg.longitude):
                return GeoPoint(from_e7(int(msg.latitude)), from_e7(int(msg.longitude)),
                                int(msg.altitude) / 1000.0)
            if kind == "GLOBAL_POSITION_INT" and (msg.lat or msg.lon):
                position = GeoPoint(from_e7(int(msg.lat)), from_e7(int(msg.lon)),
                                    int(msg.alt) / 1000.0)

    def transfer_settings(self) -> TransferSettings:
        """The settings with the windows this vehicle takes (:data:`WINDOWS`): more in flight
        than the protocol's one at a time only for a firmware known to take them."""
        upload, download = WINDOWS.get(self.flavour or "", (1, 1))
        return replace(self.settings, upload_window=max(self.settings.upload_window, upload),
                       window=max(self.settings.window, download),
                       partial_write=self.settings.partial_write or self.flavour == "ardupilot")

    def upload(self, items: Sequence[MissionItem], *, mission_type: int = 0,
               progress: ProgressCallback | None = None) -> UploadOperation:
        op = UploadOperation(list(items), self.link.send, self.clock, self._target(),
                             mission_type=mission_type, settings=self.transfer_settings(),
                             rtt=self.rtt, progress=progress)
        self.driver.run(op)
        return op

    def download(self, *, mission_type: int = 0, progress: ProgressCallback | None = None,
                 name: str = "download") -> list[MissionItem]:
        op = DownloadOperation(self.link.send, self.clock, self._target(),
                               mission_type=mission_type, settings=self.transfer_settings(),
                               rtt=self.rtt, progress=progress)
        op.name = name
        self.driver.run(op)
        return op.items

    def clear(self, *, mission_type: int = 0) -> None:
        op = ClearOperation(self.link.send, self.clock, self._target(),
                            mission_type=mission_type, settings=self.settings, rtt=self.rtt)
        self.driver.run(op)

    def check_home(self, planned: GeoPoint, *, max_distance_m: float = MAX_HOME_DISTANCE_M,
                   force: bool = False, origin: GeoPoint | None = None) -> HomeCheck:
        """Compare the vehicle's home (or position) with the planned start; raise HomeMismatch
        naming both positions in metres when it is farther than ``max_distance_m``, unless
        ``force``."""
        vehicle = self.vehicle_home()
        distance = horizontal_distance_m(planned, vehicle) if vehicle is not None else None
        check = HomeCheck(planned, vehicle, distance, max_distance_m, forced=force)
        if not check.passed and not force:
            raise HomeMismatch(f"{check.describe(origin)}, more than the {max_distance_m:g} m "
                               "allowed: move the vehicle to the start, plan from where it is, "
                               "or force the upload")
        return check

    def replace(self, mission: Mission | Sequence[MissionItem], *, verify: bool = True,
                mission_type: int = 0, on_failure: OnFailure = "restore",
                max_home_distance_m: float = MAX_HOME_DISTANCE_M, force_home: bool = False,
                progress: ProgressCallback | None = None) -> UploadOutcome:
        """Check home, keep the vehicle's mission, upload, read back (with ``verify``), and on
        a failure put the kept mission back (``on_failure="restore"``), clear the vehicle
        (``"clear"``) or leave whatever it took (``"leave"``); the error then says which the
        vehicle holds (``vehicle_holds``)."""
        if on_failure not in ON_FAILURE:
            raise MissionError(f"on_failure: must be one of {', '.join(ON_FAILURE)}, "
                               f"got {on_failure!r}")
        started = self.clock.now()
        items = list(mission.items if isinstance(mission, Mission) else mission)
        planned_for = mission.autopilot if isinstance(mission, Mission) else None
        vehicle = self.connect()
        flavour = vehicle.flavour
        if planned_for is not None and flavour is not None and flavour != planned_for:
            raise MissionError(
                f"the mission was built for {planned_for} but the vehicle on {self.endpoint} "
                f"is {flavour}: export it for {flavour!r}")
        home: HomeCheck | None = None
        if isinstance(mission, Mission) and mission.home is not None and mission_type == 0:
            home = self.check_home(mission.home, max_distance_m=max_home_distance_m,
                                   force=force_home, origin=mission.origin)
        previous = self.download(mission_type=mission_type, progress=progress,
                                 name="backup") if on_failure == "restore" else None
        tolerance = None if force_home else max_home_distance_m
        try:
            op = self.upload(items, mission_type=mission_type, progress=progress)
        except TransferError as error:
            self._recover(error, previous, mission_type, on_failure, flavour or planned_for)
            raise
        verified = False
        if verify:
            try:
                got = self.download(mission_type=mission_type, progress=progress, name="verify")
                differences = compare_items(items, got, flavour=flavour or planned_for,
                                            home_tolerance_m=tolerance)
                if differences:
                    raise VerifyMismatch(
                        f"read-back differs from the upload: {_summary(differences)}",
                        result="MAV_MISSION_ACCEPTED", partial=True)
            except TransferError as error:
                if not isinstance(error, VerifyMismatch):
                    error.args = (f"the upload was accepted but its read-back failed: {error}",)
                    error.partial = True
                self._recover(error, previous, mission_type, on_failure, flavour or planned_for)
                raise
            verified = True
        return UploadOutcome(
            result=op.result or "MAV_MISSION_ACCEPTED", verified=verified,
            item_count=len(items), target_system=self._target().system,
            target_component=self._target().component, vehicle=flavour,
            elapsed_s=self.clock.now() - started, resends=op.stats.resends,
            restarts=op.restarts, round_trip_s=self.rtt.srtt, home=home,
            previous_items=len(previous) if previous is not None else None)

    def _recover(self, error: TransferError, previous: list[MissionItem] | None,
                 mission_type: int, on_failure: OnFailure, flavour: str | None) -> None:
        """Put the vehicle back into a known state after a failed upload, and say which."""
        untouched = (isinstance(error, TransferError) and not error.partial
                     and not isinstance(error, TransferTimeout))
        if untouched:   # refused before any item was asked for: nothing was replaced
            _amend(error, "previous", "the vehicle still holds its previous mission")
            return
        if on_failure == "leave":
            _amend(error, "partial", "the vehicle may now hold a partial mission: upload "
                                     "again or clear it")
            return
        try:
            if on_failure == "clear":
                self.clear(mission_type=mission_type)
                _amend(error, "cleared", "the vehicle's mission was cleared")
                return
            assert previous is not None
            self.upload(previous, mission_type=mission_type)
            got = self.download(mission_type=mission_type, name="verify restore")
            differences = compare_items(previous, got, flavour=flavour, home_tolerance_m=None)
            if differences:
                raise VerifyMismatch(f"the restored mission reads back differently: "
                                     f"{_summary(differences)}")
        except TransferError as again:
            _amend(error, "partial", f"putting the previous mission back failed too ({again}): "
                                     "the vehicle may now hold a partial mission")
            return
        what = (f"its previous mission ({len(previous)} items) was restored" if previous
                else "its previous mission (none) was restored: it holds no mission")
        _amend(error, "previous", f"the vehicle holds its previous mission again: {what}")


#: Rounds of asking for the home at most, and rounds answered without it, before taking the
#: vehicle to have none.
HOME_ROUNDS, HOME_EMPTY_ROUNDS = 8, 2
#: (upload, download) windows per firmware. Both take whichever item they expect next, so an
#: upload may send items ahead of the request; ArduPilot answers every item request on its
#: own, PX4 only the one it expects (any other aborts its send).
WINDOWS: dict[str, tuple[int, int]] = {"ardupilot": (6, 16), "px4": (6, 1)}


#: What an operation says of a vehicle it left mid-transfer, before anyone looked.
_MAYBE_PARTIAL = "; the vehicle may now hold a partial mission"


def _amend(error: TransferError, holds: str, note: str) -> None:
    """Say what the vehicle holds now, instead of what it may hold."""
    error.vehicle_holds = holds
    error.partial = holds == "partial"
    text = str(error.args[0]) if error.args else ""
    text = text.replace(_MAYBE_PARTIAL, "").replace(
        "; it may now hold a partial mission", "").replace(
        ": the vehicle may hold the whole mission or part of it", "")
    error.args = (f"{text}; {note}" if text else note,)


def _settings(timeout_s: float | None, deadline_s: float | None,
              stall_timeout_s: float | None) -> TransferSettings:
    for name, value in (("timeout_s", timeout_s), ("deadline_s", deadline_s),
                        ("stall_timeout_s", stall_timeout_s)):
        if value is not None and not (isinstance(value, int | float) and math.isfinite(value)
                                      and value > 0):
            raise MissionError(f"{name}: must be a positive number of seconds, got {value!r}")
    defaults = TransferSettings()
    initial = timeout_s if timeout_s is not None else defaults.initial_timeout_s
    return TransferSettings(
        initial_timeout_s=initial, min_timeout_s=min(defaults.min_timeout_s, initial),
        max_timeout_s=max(defaults.max_timeout_s, initial), deadline_s=deadline_s,
        stall_timeout_s=stall_timeout_s if stall_timeout_s is not None
        else defaults.stall_timeout_s)


def _open(endpoint: str, settings: TransferSettings, target_system: int | None,
          target_component: int | None) -> MissionClient:
    target = Target(target_system, target_component if target_component is not None else 1) \
        if target_system is not None else None
    link = PymavlinkLink(endpoint, source_system=GCS_SYSTEM, source_component=GCS_COMPONENT)
    return MissionClient(link, settings=settings, target=target, endpoint=endpoint)


def upload_mission(endpoint: str, mission: Mission | Sequence[MissionItem], *,
                   verify: bool = False, on_failure: OnFailure = "restore",
                   max_home_distance_m: float = MAX_HOME_DISTANCE_M, force_home: bool = False,
                   timeout_s: float | None = None, deadline_s: float | None = None,
                   stall_timeout_s: float | None = None,
                   progress: ProgressCallback | None = None, target_system: int | None = None,
                   target_component: int | None = None, mission_type: int = 0) -> UploadOutcome:
    """Upload (and with ``verify`` read back and compare) through :meth:`MissionClient.replace`.

    ``timeout_s`` is the first resend timeout, before the round trip is measured (default
    0.5 s); ``stall_timeout_s`` how long the vehicle may make no progress (default 10 s: a
    silent endpoint fails after that); ``deadline_s`` the most the upload may take (default
    30 s + 2 s per item). Raises MissionError for items a vehicle would refuse, HomeMismatch
    for a vehicle far from the start, TransferTimeout for a silent vehicle, TransferRejected
    naming the MAV_MISSION_RESULT, VerifyMismatch, LinkError; a TransferError's
    ``vehicle_holds`` says what the vehicle holds afterwards."""
    started = time.monotonic()
    settings = _settings(timeout_s, deadline_s, stall_timeout_s)
    items = list(mission.items if isinstance(mission, Mission) else mission)
    validate_items(items, mission.autopilot if isinstance(mission, Mission) else None)
    if not (math.isfinite(max_home_distance_m) and max_home_distance_m >= 0):
        raise MissionError(f"max_home_distance_m: must be a distance in metres, got "
                           f"{max_home_distance_m!r}")
    client = _open(endpoint, settings, target_system, target_component)
    try:
        outcome = client.replace(mission, verify=verify, mission_type=mission_type,
                                 on_failure=on_failure, max_home_distance_m=max_home_distance_m,
                                 force_home=force_home, progress=progress)
        return replace(outcome, elapsed_s=time.monotonic() - started)
    finally:
        client.link.close()


def download_mission(endpoint: str, *, timeout_s: float | None = None,
                     stall_timeout_s: float | None = None,
                     progress: ProgressCallback | None = None, target_system: int | None = None,
                     target_component: int | None = None,
                     mission_type: int = 0) -> list[MissionItem]:
    """The vehicle's mission as items (ArduPilot: home at seq 0)."""
    client = _open(endpoint, _settings(timeout_s, None, stall_timeout_s), target_system,
                   target_component)
    try:
        client.connect()
        return client.download(mission_type=mission_type, progress=progress)
    finally:
        client.link.close()


def clear_mission(endpoint: str, *, timeout_s: float | None = None,
                  stall_timeout_s: float | None = None, target_system: int | None = None,
                  target_component: int | None = None,
                  mission_type: int = MAV_MISSION_TYPE_ALL) -> None:
    """MISSION_CLEAR_ALL (by default of every mission type)."""
    client = _open(endpoint, _settings(timeout_s, None, stall_timeout_s), target_system,
                   target_component)
    try:
        client.connect()
        client.clear(mission_type=mission_type)
    finally:
        client.link.close()
