"""A loopback mock autopilot (SPEC §5): heartbeat, mission upload, download and clear, home
and position, with fault injection. Flavours:

* ``ardupilot`` (as ArduCopter 4.7 does in SITL, which a test compares it with item by item):
  heartbeats as ArduPilot (MAV_AUTOPILOT_ARDUPILOTMEGA); requests items with the legacy
  MISSION_REQUEST and re-requests every second; answers an out-of-sequence item with a non-fatal
  MAV_MISSION_INVALID_SEQUENCE ack and an item outside a receive (a repeated last item too)
  with MAV_MISSION_ERROR; starts a receive over on a repeated MISSION_COUNT; gives a receive up
  after ``transfer_timeout_s`` (8 s) without a new item, with MAV_MISSION_OPERATION_CANCELLED;
  is not atomic (MISSION_COUNT truncates the stored mission, items replace slots one by one, a
  failed upload leaves a partial mission; an item 0 sent to an empty mission is appended after
  the home slot, as the firmware does); keeps every item as the firmware keeps it
  (:mod:`gcs_planner.mavlink.firmware`: parameters converted or dropped, centimetre altitudes,
  frames of commands without a location) and refuses what it refuses; takes
  MISSION_WRITE_PARTIAL_LIST (rewrites those items, acks ACCEPTED after the last); on download,
  seq 0 is its home, 0/0/0 while it has none (``home=None``: no GPS fix yet).
* ``px4``: heartbeats as PX4; MISSION_REQUEST_INT; ignores out-of-sequence items; answers a
  repeated MISSION_COUNT by re-requesting item 0 if it has none yet, else with
  MAV_MISSION_ERROR ("busy"), and goes on; drops a receive silently after
  ``transfer_timeout_s`` (5 s) without hearing an item or a COUNT; acks an item outside a
  receive with MAV_MISSION_ERROR, except a repeated last item, which it re-acks ACCEPTED (a lost
  final ACK); keeps the old mission until an upload completes; refuses terrain frames with
  MAV_MISSION_UNSUPPORTED_FRAME. (PX4's mavlink_mission.cpp does each of these.)

Both answer MAV_CMD_REQUEST_MESSAGE for HOME_POSITION and GLOBAL_POSITION_INT (once they have a
``home``; the ack comes either way, as ArduPilot's does).

Faults act on whole messages, each way: loss, duplicates, reordering (a message held back so
later ones overtake it), a fixed delay, and a chosen MAV_MISSION_RESULT at a chosen seq (for the
first ``result_times`` uploads that reach it).
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import math
import random
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Literal

from pymavlink.dialects.v20 import common as mavlink

from gcs_planner.errors import LinkError
from gcs_planner.geo import GeoPoint, to_e7
from gcs_planner.mavlink.background import BackgroundLoop
from gcs_planner.mavlink.firmware import ARDUPILOT, storage_model
from gcs_planner.mavlink.link import PymavlinkLink, parse_endpoint
from gcs_planner.mavlink.wire import (
    GLOBAL_POSITION_INT_ID,
    HOME_POSITION_ID,
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_INVALID_SEQUENCE,
    MAV_MISSION_OPERATION_CANCELLED,
    MAV_MISSION_TYPE_ALL,
    Message,
    ack_message,
    count_message,
    heartbeat_message,
    item_from_message,
    item_message,
    legacy_item_message,
    request_int_message,
    request_message,
    result_code,
)
from gcs_planner.mission.items import (
    GLOBAL_FRAMES,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    SUPPORTED_FRAMES,
    TERRAIN_FRAMES,
    MissionItem,
    float32,
)

Flavour = Literal["ardupilot", "px4"]
#: (re-request interval, receive timeout) of each flavour, seconds (ArduPilot's
#: MissionItemProtocol: 1 s and 8 s; PX4's mavlink_mission: 250 ms and 5 s).
TIMERS: dict[str, tuple[float, float]] = {"ardupilot": (1.0, 8.0), "px4": (0.25, 5.0)}


@dataclass(frozen=True)
class Faults:
    """What the mock does to traffic. ``loss`` applies each way unless ``loss_in`` (to the mock)
    or ``loss_out`` (from it) is given; ``result`` (a MAV_MISSION_RESULT name or number) answers
    the upload item ``result_seq`` (None: the MISSION_COUNT)."""

    loss: float = 0.0
    loss_in: float | None = None
    loss_out: float | None = None
    duplicate: float = 0.0
    reorder: float = 0.0
    delay_s: float = 0.0
    result: str | int | None = None
    result_seq: int | None = None
    result_times: int | None = None
    seed: int | None = None

    def __post_init__(self) -> None:
        for name in ("loss", "loss_in", "loss_out", "duplicate", "reorder"):
            value = getattr(self, name)
            if value is not None and not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {value}")
        if self.delay_s < 0:
            raise ValueError("delay_s must be >= 0")
        if self.result is not None:
            result_code(self.result)
        if self.result_times is not None and self.result_times < 0:
            raise ValueError("result_times must be >= 0")


class FaultyChannel:
    """Messages in, messages out when due, with loss, duplicates, reordering and delay."""

    #: How far a reordered message is held back, at most.
    REORDER_HOLD_S = 0.03

    def __init__(self, loss: float, duplicate: float, reorder: float, delay_s: float,
                 rng: random.Random) -> None:
        self.loss, self.duplicate, self.reorder, self.delay_s = loss, duplicate, reorder, delay_s
        self.rng = rng
        self._queue: list[tuple[float, int, Message]] = []
        self._order = itertools.count()
        self.dropped = 0

    def push(self, msg: Message, now: float) -> None:
        if self.loss and self.rng.random() < self.loss:
            self.dropped += 1
            return
        copies = 2 if self.duplicate and self.rng.random() < self.duplicate else 1
        for _ in range(copies):
            due = now + self.delay_s
            if self.reorder and self.rng.random() < self.reorder:
                due += self.rng.uniform(0.002, self.REORDER_HOLD_S)
            heapq.heappush(self._queue, (due, next(self._order), msg))

    def due(self, now: float) -> list[Message]:
        out: list[Message] = []
        while self._queue and self._queue[0][0] <= now:
            out.append(heapq.heappop(self._queue)[2])
        return out

    def next_due(self) -> float:
        return self._queue[0][0] if self._queue else math.inf


@dataclass
class _Receiving:
    """An upload being received: items ``first`` .. ``count - 1`` (``first`` > 0: a partial
    write)."""

    mission_type: int
    count: int
    partner: tuple[int, int]
    items: list[MissionItem] = field(default_factory=list)
    next_request_at: float = 0.0
    last_heard: float = 0.0   # ardupilot: the last item taken; px4: the last item or COUNT seen
    first: int = 0

    @property
    def expected(self) -> int:
        return self.first + len(self.items)


class MockAutopilot(BackgroundLoop):
    """An in-process vehicle on ``listen`` (a pymavlink URL; ``udpin:127.0.0.1:0`` picks a free
    port). Use as a context manager, or ``start()`` / ``stop()``; ``endpoint`` is the URL a
    ground station connects to."""

    THREAD_NAME = "mock-autopilot"

    def __init__(self, listen: str = "udpin:127.0.0.1:0", *, flavour: Flavour = "px4",
                 faults: Faults | None = None, system: int = 1, component: int = 1,
                 request_interval_s: float | None = None,
                 transfer_timeout_s: float | None = None, heartbeat_interval_s: float = 1.0,
                 home: GeoPoint | None = None, capacity: int = 1000) -> None:
        if flavour not in ("ardupilot", "px4"):
            raise ValueError(f"flavour must be 'ardupilot' or 'px4', got {flavour!r}")
        super().__init__()
        parsed = parse_endpoint(listen)
        self.scheme, self.host = parsed.scheme, parsed.host
        self.listen = listen
        self.flavour: Flavour = flavour
        self.faults = faults or Faults()
        self.system, self.component = system, component
        interval, timeout = TIMERS[flavour]
        self.request_interval_s = interval if request_interval_s is None else request_interval_s
        self.transfer_timeout_s = timeout if transfer_timeout_s is None else transfer_timeout_s
        self.heartbeat_interval_s = heartbeat_interval_s
        self.home = home
        self.capacity = capacity
        self.received: Counter[str] = Counter()
        self.sent: Counter[str] = Counter()
        self.acks: list[str] = []
        self._missions: dict[int, list[MissionItem]] = {0: [], 1: [], 2: []}
        self._receiving: _Receiving | None = None
        self._completed: tuple[int, int] | None = None  # (mission_type, count) of the last upload
        self._results_given = 0
        self._partner = (255, 190)
        rng = random.Random(self.faults.seed)
        f = self.faults
        self._inbound = FaultyChannel(f.loss if f.loss_in is None else f.loss_in, f.duplicate,
                                      f.reorder, f.delay_s, rng)
        self._outbound = FaultyChannel(f.loss if f.loss_out is None else f.loss_out,
                                       f.duplicate, f.reorder, f.delay_s, rng)
        self._lock = threading.RLock()
        self._link: PymavlinkLink | None = None
        self._next_heartbeat = 0.0

    # --- lifecycle (start, stop and the with block: BackgroundLoop's) ---
    def _open(self) -> None:
        self._link = PymavlinkLink(self.listen, source_system=self.system,
                                   source_component=self.component)
        self._stop.clear()  # a stopped mock may start again

    def _close(self) -> None:
        if self._link is not None:
            self._link.close()
            self._link = None

    @property
    def port(self) -> int:
        if self._link is None:
            raise LinkError("the mock autopilot is not started")
        return self._link.local_port

    @property
    def endpoint(self) -> str:
        """Where a ground station reaches this mock (udpin -> udpout, tcpin -> tcp)."""
        peer = {"udpin": "udpout", "udp": "udpout", "tcpin": "tcp"}.get(self.scheme)
        if peer is None:
            raise LinkError(f"the mock on {self.listen} connects out; listen on that address")
        return f"{peer}:{self.host}:{self.port}"

    def mission(self, mission_type: int = 0) -> list[MissionItem]:
        """What the vehicle stores now (ArduPilot: as it keeps items, seq 0 the home slot as
        uploaded, before the read-back puts its home there)."""
        with self._lock:
            return list(self._missions.get(mission_type, []))

    def set_mission(self, items: list[MissionItem], mission_type: int = 0) -> None:
        """Store ``items`` as if uploaded (ArduPilot: as the firmware keeps them)."""
        model = storage_model(self.flavour)
        with self._lock:
            self._missions[mission_type] = [model.stored(item) for item in items]

    # --- the loop ---
    def _run(self) -> None:
        link = self._link
        assert link is not None
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                if now >= self._next_heartbeat:
                    self._emit(heartbeat_message(
                        int(mavlink.MAV_TYPE_QUADROTOR),
                        int(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA if self.flavour == "ardupilot"
                            else mavlink.MAV_AUTOPILOT_PX4),
                        base_mode=int(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                        system_status=int(mavlink.MAV_STATE_STANDBY)), now)
                    self._next_heartbeat = now + self.heartbeat_interval_s
                for msg in self._inbound.due(now):
                    self._handle(msg, now)
                self._tick(now)
                for msg in self._outbound.due(now):
                    with contextlib.suppress(LinkError):  # no peer yet (tcpin), or it left
                        link.send(msg)
                    self.sent[msg.get_type()] += 1
                wake = min(self._inbound.next_due(), self._outbound.next_due(),
                           self._next_heartbeat, self._next_timer())
            try:
                msg = link.recv(max(0.0, min(wake - time.monotonic(), 0.02)))
            except LinkError:
                msg = None
            if msg is not None:
                with self._lock:
                    self._inbound.push(msg, time.monotonic())

    def _next_timer(self) -> float:
        receiving = self._receiving
        if receiving is None:
            return math.inf
        return min(receiving.next_request_at,
                   receiving.last_heard + self.transfer_timeout_s + 1e-6)

    def _emit(self, msg: Message, now: float) -> None:
        self._outbound.push(msg, now)

    def _ack(self, result: int, mission_type: int, now: float) -> None:
        self.acks.append(mavlink.enums["MAV_MISSION_RESULT"][result].name)
        self._emit(ack_message(*self._partner, result, mission_type), now)

    # --- the vehicle ---
    def _handle(self, msg: Message, now: float) -> None:
        kind = msg.get_type()
        self.received[kind] += 1
        if getattr(msg, "target_system", 0) not in (0, self.system):
            return
        if getattr(msg, "target_component", 0) not in (0, self.component):
            return
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "HEARTBEAT":
            # answer a ground station's heartbeat at once, so that connecting does not wait for
            # the next 1 Hz beat
            self._next_heartbeat = now
            return
        self._partner = partner
        mission_type = int(getattr(msg, "mission_type", 0))
        if kind == "MISSION_COUNT":
            self._on_count(int(msg.count), mission_type, now)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_item(msg, mission_type, now)
        elif kind == "MISSION_WRITE_PARTIAL_LIST":
            self._on_partial(int(msg.start_index), int(msg.end_index), mission_type, now)
        elif kind == "MISSION_REQUEST_LIST":
            self._emit(count_message(*self._partner, len(self._missions.get(mission_type, [])),
                                     mission_type), now)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._on_request(int(msg.seq), mission_type, kind == "MISSION_REQUEST", now)
        elif kind == "MISSION_CLEAR_ALL":
            for key in (self._missions if mission_type == MAV_MISSION_TYPE_ALL
                        else [mission_type]):
                self._missions[key] = []
            self._receiving = None
            self._ack(MAV_MISSION_ACCEPTED, mission_type, now)
        elif kind == "COMMAND_LONG":
            self._on_command(msg, now)

    def _on_command(self, msg: Message, now: float) -> None:
        wanted = int(msg.param1)
        requests_message = int(msg.command) == int(mavlink.MAV_CMD_REQUEST_MESSAGE)
        known = requests_message and wanted in (int(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
                                                HOME_POSITION_ID, GLOBAL_POSITION_INT_ID)
        self._emit(mavlink.MAVLink_command_ack_message(
            int(msg.command), int(mavlink.MAV_RESULT_ACCEPTED if known
                                  else mavlink.MAV_RESULT_UNSUPPORTED),
            0, 0, *self._partner), now)
        if not known:
            return
        if wanted == int(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION):
            capabilities = int(mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                               | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                               | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                               | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
            self._emit(mavlink.MAVLink_autopilot_version_message(
                capabilities, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0, [0] * 18), now)
            return
        home = self.home
        if home is None:    # no GPS fix: acked, and nothing sent
            return
        lat, lon, alt_mm = to_e7(home.lat), to_e7(home.lon), round(home.alt_amsl_m * 1000)
        if wanted == HOME_POSITION_ID:
            self._emit(mavlink.MAVLink_home_position_message(
                lat, lon, alt_mm, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0), now)
        else:
            self._emit(mavlink.MAVLink_global_position_int_message(
                int(now * 1000) & 0xFFFFFFFF, lat, lon, alt_mm, 0, 0, 0, 0, 0), now)

    def _request(self, receiving: _Receiving, now: float) -> None:
        seq = receiving.expected
        make = request_message if self.flavour == "ardupilot" else request_int_message
        self._emit(make(*receiving.partner, seq, receiving.mission_type), now)
        receiving.next_request_at = now + self.request_interval_s

    def _on_count(self, count: int, mission_type: int, now: float) -> None:
        receiving = self._receiving
        if self.flavour == "px4" and receiving is not None:
            receiving.last_heard = now
            if receiving.items:   # PX4: "Mission upload busy, already receiving waypoint"
                self._ack(int(mavlink.MAV_MISSION_ERROR), receiving.mission_type, now)
            else:                 # PX4: "looks like our MISSION_REQUEST was lost, try again"
                self._request(receiving, now)
            return
        self._completed = None
        forced = self._forced_result(None)
        if forced is not None:
            self._ack(forced, mission_type, now)
            return
        if count > self.capacity:
            self._ack(int(mavlink.MAV_MISSION_NO_SPACE), mission_type, now)
            return
        if self.flavour == "ardupilot":
            self._missions[mission_type] = self._missions.get(mission_type, [])[:count]
        if count == 0:
            self._missions[mission_type] = []
            self._receiving = None
            self._ack(MAV_MISSION_ACCEPTED, mission_type, now)
            return
        self._receiving = _Receiving(mission_type, count, self._partner, last_heard=now)
        self._request(self._receiving, now)

    def _on_partial(self, start: int, end: int, mission_type: int, now: float) -> None:
        """ArduPilot rewrites items start..end of its mission (in SITL: requests each, acks
        ACCEPTED after the last; an end of -1 or past the mission is MAV_MISSION_ERROR; one that
        comes while a transfer is being received is MAV_MISSION_DENIED). PX4 takes no partial
        writes."""
        if self.flavour != "ardupilot":
            self._ack(int(mavlink.MAV_MISSION_UNSUPPORTED), mission_type, now)
            return
        if self._receiving is not None:   # "someone is already uploading a mission"
            self._ack(int(mavlink.MAV_MISSION_DENIED), mission_type, now)
            return
        stored = self._missions.get(mission_type, [])
        if not 0 <= start <= end < len(stored):
            self._ack(int(mavlink.MAV_MISSION_ERROR), mission_type, now)
            return
        self._completed = None
        self._receiving = _Receiving(mission_type, end + 1, self._partner, last_heard=now,
                                     first=start)
        self._request(self._receiving, now)

    def _forced_result(self, seq: int | None) -> int | None:
        f = self.faults
        if f.result is None or f.result_seq != seq:
            return None
        if f.result_times is not None and self._results_given >= f.result_times:
            return None
        self._results_given += 1
        return result_code(f.result)

    def _check(self, item: MissionItem) -> int | None:
        if item.frame not in SUPPORTED_FRAMES:
            return int(mavlink.MAV_MISSION_UNSUPPORTED_FRAME)
        if self.flavour == "px4" and item.frame in TERRAIN_FRAMES:
            return int(mavlink.MAV_MISSION_UNSUPPORTED_FRAME)
        if item.frame in GLOBAL_FRAMES:
            if not -900_000_000 <= item.x <= 900_000_000:
                return int(mavlink.MAV_MISSION_INVALID_PARAM5_X)
            if not -1_800_000_000 <= item.y <= 1_800_000_000:
                return int(mavlink.MAV_MISSION_INVALID_PARAM6_Y)
        if not math.isfinite(item.z):
            return int(mavlink.MAV_MISSION_INVALID_PARAM7)
        return storage_model(self.flavour).refusal(item)

    def _on_item(self, msg: Message, mission_type: int, now: float) -> None:
        seq = int(msg.seq)
        receiving = self._receiving
        if receiving is None or receiving.mission_type != mission_type:
            done = self._completed
            if self.flavour == "px4" and done == (mission_type, seq + 1):   # a lost final ACK
                self._ack(MAV_MISSION_ACCEPTED, mission_type, now)
            else:                                                           # no transfer
                self._ack(int(mavlink.MAV_MISSION_ERROR), mission_type, now)
            return
        expected = receiving.expected
        if self.flavour == "px4":
            receiving.last_heard = now
        if seq != expected:
            if self.flavour == "ardupilot":
                self._ack(MAV_MISSION_INVALID_SEQUENCE, mission_type, now)
            return
        forced = self._forced_result(seq)
        item = item_from_message(msg)
        problem = forced if forced is not None else self._check(item)
        if problem is not None:
            self._receiving = None
            self._ack(problem, mission_type, now)
            return
        if self.flavour == "ardupilot":
            item = ARDUPILOT.stored(item)
            stored = self._missions.setdefault(mission_type, [])
            if seq < len(stored):
                stored[seq] = item
            else:   # AP_Mission::add_cmd writes home first into an empty mission
                if not stored and mission_type == 0:
                    stored.append(self._home_item())
                stored.append(item)
        receiving.items.append(item)
        receiving.last_heard = now
        if receiving.expected == receiving.count:
            if self.flavour == "px4":
                self._missions[mission_type] = receiving.items
            self._receiving = None
            self._completed = (mission_type, receiving.count)
            self._ack(MAV_MISSION_ACCEPTED, mission_type, now)
        else:
            self._request(receiving, now)

    def _home_item(self) -> MissionItem:
        """Seq 0 as ArduPilot reads it back: its home, or zeros before a GPS fix."""
        home = self.home
        x, y, z = (to_e7(home.lat), to_e7(home.lon), float32(home.alt_amsl_m)) if home \
            else (0, 0, 0.0)
        return MissionItem(seq=0, frame=MAV_FRAME_GLOBAL, command=MAV_CMD_NAV_WAYPOINT,
                           current=0, autocontinue=1, param1=0.0, param2=0.0, param3=0.0,
                           param4=0.0, x=x, y=y, z=z)

    def _on_request(self, seq: int, mission_type: int, legacy: bool, now: float) -> None:
        stored = self._missions.get(mission_type, [])
        if not 0 <= seq < len(stored):
            self._ack(MAV_MISSION_INVALID_SEQUENCE, mission_type, now)
            return
        item = stored[seq].with_seq(seq)
        if self.flavour == "ardupilot" and seq == 0 and mission_type == 0:
            item = self._home_item()
        make = legacy_item_message if legacy else item_message
        self._emit(make(item, *self._partner), now)

    def _tick(self, now: float) -> None:
        receiving = self._receiving
        if receiving is None:
            return
        if now - receiving.last_heard > self.transfer_timeout_s:
            self._receiving = None
            if self.flavour == "ardupilot":  # "Mission upload timeout"; PX4 goes idle silently
                self._ack(MAV_MISSION_OPERATION_CANCELLED, receiving.mission_type, now)
            return
        if now >= receiving.next_request_at:
            self._request(receiving, now)

