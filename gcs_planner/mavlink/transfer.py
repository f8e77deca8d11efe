"""Mission transfer state machines (SPEC §5), after MAVSDK's MavlinkMissionTransferClient: one
operation object per upload, download or clear, with named steps, one handler per message type,
and an injected ``send`` and clock. A :class:`Driver` runs one over a
:class:`~gcs_planner.mavlink.link.Link`.

An operation never sleeps: it says when it next wants attention (``deadline``) and is told about
messages (:meth:`Operation.handle`) and the passing of time (:meth:`Operation.poll`).

The link may be a telemetry radio (hundreds of milliseconds each way, lossy), so no timeout is
fixed: the resend timeout follows the measured round trip as TCP's does (:class:`RoundTripTimer`,
RFC 6298), and a transfer ends in failure only when the vehicle has made no progress for
``stall_timeout_s`` or the whole transfer has run past its deadline, never after a count of
resends. A transfer the vehicle cancels (ArduPilot after 8 s without an item) is started over.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gcs_planner.errors import TransferError, TransferRejected, TransferTimeout
from gcs_planner.mavlink.link import GCS_COMPONENT, GCS_SYSTEM, Clock, Link
from gcs_planner.mavlink.wire import (
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_DENIED,
    MAV_MISSION_ERROR,
    MAV_MISSION_INVALID_SEQUENCE,
    MAV_MISSION_OPERATION_CANCELLED,
    MAV_MISSION_TYPE_ALL,
    Message,
    ack_message,
    clear_all_message,
    count_message,
    item_from_message,
    item_message,
    request_int_message,
    request_list_message,
    result_name,
    write_partial_message,
)
from gcs_planner.mission.items import MissionItem


@dataclass(frozen=True)
class TransferSettings:
    """How long to wait, in seconds.

    * ``initial_timeout_s``: the resend timeout before any round trip has been measured (RFC
      6298 has 1 s for the Internet; a telemetry radio answers well within half a second, and
      the first exchanges of an upload, on a link that loses half of them, should not wait a
      second each); then the timeout is the smoothed round trip plus four times its variation,
      kept within [``min_timeout_s``, ``max_timeout_s``] and doubled after a timeout.
    * ``stall_timeout_s``: give up when the vehicle has said nothing about the transfer this
      long (a silent or dead vehicle; also the wait for its first heartbeat).
    * ``deadline_s``: give up when the whole transfer takes longer, even while it progresses;
      None: 30 s plus 2 s per item.
    * ``window``: item requests a download keeps in flight (1 for a vehicle that answers only
      the request it expects, as PX4).
    * ``upload_window``: items an upload sends ahead of the one requested (1: only what is
      asked for, as the protocol has it; more for a vehicle known to take whichever item it
      expects next, as ArduPilot and PX4 do, which saves a round trip per item on a radio).
    * ``partial_write``: the vehicle takes MISSION_WRITE_PARTIAL_LIST (ArduPilot): a lost final
      ACK is recovered by rewriting the items not yet confirmed, not by the whole upload.
    * ``copies``: copies of each message whose loss stalls a transfer (None: two on a long or
      unmeasured link, one on a short one; see :meth:`RoundTripTimer.copies`).
    """

    initial_timeout_s: float = 0.5
    min_timeout_s: float = 0.05
    max_timeout_s: float = 4.0
    stall_timeout_s: float = 10.0
    deadline_s: float | None = None
    window: int = 1
    upload_window: int = 1
    partial_write: bool = False
    copies: int | None = None

    def __post_init__(self) -> None:
        for name in ("initial_timeout_s", "min_timeout_s", "max_timeout_s", "stall_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a positive number of seconds, got {value!r}")
        if self.min_timeout_s > self.max_timeout_s:
            raise ValueError("min_timeout_s must not exceed max_timeout_s")
        if self.deadline_s is not None and not (math.isfinite(self.deadline_s)
                                                and self.deadline_s > 0):
            raise ValueError(f"deadline_s: must be a positive number of seconds, got "
                             f"{self.deadline_s!r}")
        for name in ("window", "upload_window"):
            if not 1 <= getattr(self, name) <= 64:
                raise ValueError(f"{name}: must be 1..64, got {getattr(self, name)!r}")
        if self.copies is not None and not 1 <= self.copies <= 4:
            raise ValueError(f"copies: must be 1..4, got {self.copies!r}")

    def deadline_for(self, items: int) -> float:
        return self.deadline_s if self.deadline_s is not None else 30.0 + 2.0 * items


class RoundTripTimer:
    """The resend timeout of RFC 6298 (TCP): smoothed round trip ``srtt`` and its variation
    ``rttvar`` from samples of exchanges sent once (Karn: a reply to a re-sent message is
    ambiguous and not sampled), RTO = srtt + max(G, 4 rttvar), doubled after timeouts in a row
    (see :attr:`BACKOFF_AFTER`) and back to RTO once the vehicle answers again. Shared by the
    operations over one link, so each starts from what the last one measured."""

    #: The clock granularity G of RFC 6298, and the least variation assumed for a loopback link.
    GRANULARITY_S = 0.01
    #: The timeout doubles once, after this many timeouts in a row. TCP backs off on every
    #: timeout, without limit, because its losses mean congestion; a radio loses packets to
    #: noise (30 % each way fails half the exchanges, often twice in a row), and a silent
    #: vehicle is given up on by time, not by count, so resends keep coming.
    BACKOFF_AFTER = 3
    MAX_BACKOFF = 1
    SHORT_LINK_S = 0.03

    def __init__(self, settings: TransferSettings) -> None:
        self.settings = settings
        self.srtt: float | None = None
        self.rttvar = 0.0
        self.rto = settings.initial_timeout_s
        self.backoff = 0
        self.expired_in_row = 0
        self.samples = 0
        self.outliers = 0

    def sample(self, rtt: float) -> None:
        """One round trip. A sample over three times the smoothed round trip of a long link is
        dropped: it is the vehicle's own re-request (ArduPilot's comes a second later) after
        its first was lost, which Karn's rule cannot tell from an answer."""
        rtt = max(0.0, rtt)
        if self.srtt is not None and self.srtt >= self.SHORT_LINK_S and rtt > 3 * self.srtt:
            self.outliers += 1
            return
        if self.srtt is None:
            self.srtt, self.rttvar = rtt, rtt / 2
        else:
            self.rttvar = 0.75 * self.rttvar + 0.25 * abs(self.srtt - rtt)
            self.srtt = 0.875 * self.srtt + 0.125 * rtt
        self.rto = self.srtt + max(self.GRANULARITY_S, 4 * self.rttvar)
        self.samples += 1

    def copies(self) -> int:
        """How many copies of a message whose loss stalls a transfer go out: the settings'
        ``copies``, else two on a long link or one not measured yet (a radio loses packets to
        noise, so each copy is a fresh chance: 30 % loss each way drops one exchange in two, a
        doubled request one in four), one on a short link."""
        if self.settings.copies is not None:
            return self.settings.copies
        return 1 if self.srtt is not None and self.srtt < self.SHORT_LINK_S else 2

    def pacing_s(self) -> float:
        """The gap between items sent back to back, so that the jitter of a long link (a radio,
        a relay) reorders fewer of them: half the round trip's variation, at most 50 ms (more
        keeps the vehicle waiting longer than the reordering costs: measured on a model of
        ArduPilot behind 30 % loss and 100 +- 20 ms each way). None on a short link (a round
        trip under :attr:`SHORT_LINK_S`: loopback, a cable), whose variation is the vehicle's
        loop, not the link's."""
        if self.srtt is None or self.srtt < self.SHORT_LINK_S:
            return 0.0
        return min(0.05, 0.5 * self.rttvar)

    def base_timeout(self) -> float:
        """The timeout without the backoff."""
        s = self.settings
        return min(s.max_timeout_s, max(s.min_timeout_s, self.rto))

    def timeout(self) -> float:
        return min(self.settings.max_timeout_s, math.ldexp(self.base_timeout(), self.backoff))

    def expired(self) -> None:
        self.expired_in_row += 1
        if self.expired_in_row >= self.BACKOFF_AFTER:
            self.backoff = min(self.backoff + 1, self.MAX_BACKOFF)

    def answered(self) -> None:
        self.backoff = self.expired_in_row = 0


@dataclass(frozen=True)
class Target:
    """The vehicle's system and component id (0 = any)."""

    system: int
    component: int


@dataclass(frozen=True)
class TransferProgress:
    """Reported on every step: ``done`` of ``total`` items moved."""

    operation: str
    step: str
    done: int
    total: int


ProgressCallback = Callable[[TransferProgress], None]


@dataclass
class TransferStats:
    sent: int = 0
    resends: int = 0
    ignored: int = 0
    duplicate_requests: int = 0
    nonfatal_acks: int = 0


class Operation:
    """Common machinery: message filtering and dispatch, the resend timer, the stall timer and
    the overall deadline."""

    name = "operation"
    #: A MAV_MISSION_ERROR becomes final only when the vehicle answers with nothing but errors
    #: for this many timeouts and this long (ArduPilot acks every stray item of an upload that
    #: has just ended with one, and a link may deliver them late; PX4 is "busy" for a while).
    ERROR_TIMEOUTS = 3
    ERROR_PATIENCE_S = 1.0

    def __init__(self, send: Callable[[Message], None], clock: Clock, target: Target, *,
                 mission_type: int = 0, settings: TransferSettings | None = None,
                 rtt: RoundTripTimer | None = None, progress: ProgressCallback | None = None,
                 own_system: int = GCS_SYSTEM, own_component: int = GCS_COMPONENT) -> None:
        self._send_raw = send
        self.clock = clock
        self.target = target
        self.mission_type = mission_type
        self.settings = settings or TransferSettings()
        self.rtt = rtt or RoundTripTimer(self.settings)
        self._progress = progress
        self.own_system = own_system
        self.own_component = own_component
        self.step: enum.Enum = self.initial_step()
        self.timer = math.inf
        self.started_at = clock.now()
        self.heard_at = self.started_at
        self.give_up_at = math.inf
        self.stats = TransferStats()
        self.error: TransferError | None = None
        self.finished = False
        self.handlers: dict[str, Callable[[Message], None]] = {}
        self._error_timeouts = 0
        self._errors_since: float | None = None

    # --- to be provided by each operation ---
    def initial_step(self) -> enum.Enum:
        raise NotImplementedError

    def start(self) -> None:
        raise NotImplementedError

    def on_timeout(self) -> None:
        raise NotImplementedError

    def stalled(self) -> TransferError:
        """The error when the vehicle made no progress for ``stall_timeout_s``."""
        raise NotImplementedError

    def overdue(self) -> TransferError:
        """The error when the transfer ran past its deadline."""
        raise NotImplementedError

    # --- shared ---
    @property
    def done(self) -> bool:
        return self.finished or self.error is not None

    @property
    def deadline(self) -> float:
        """When the operation next wants to be polled."""
        if self.done:
            return math.inf
        return min(self.timer, self.heard_at + self.settings.stall_timeout_s, self.give_up_at)

    def begin(self, items: int) -> None:
        self.started_at = self.heard_at = self.clock.now()
        self.give_up_at = self.started_at + self.settings.deadline_for(items)

    def send(self, msg: Message, copies: int = 1) -> None:
        for _ in range(copies):
            self.stats.sent += 1
            self._send_raw(msg)

    def send_control(self, msg: Message) -> None:
        """A message whose loss stalls the transfer (COUNT, REQUEST_LIST, CLEAR_ALL, a request
        asked again): in :meth:`RoundTripTimer.copies` copies. Each side takes a repeat of
        these as the same message (the vehicle re-requests, we drop a repeated answer)."""
        self.send(msg, self.rtt.copies())

    def arm(self) -> None:
        self.timer = self.clock.now() + self.rtt.timeout()

    def report(self, done: int, total: int) -> None:
        if self._progress is not None:
            self._progress(TransferProgress(self.name, self.step.name.lower(), done, total))

    def succeed(self, step: enum.Enum) -> None:
        self.step = step
        self.finished = True
        self.timer = math.inf

    def fail(self, error: TransferError, step: enum.Enum) -> None:
        self.step = step
        self.error = error
        self.timer = math.inf

    def progress_made(self) -> None:
        self.rtt.answered()
        self._error_timeouts = 0
        self._errors_since = None

    def error_persists(self) -> bool:
        """Count a timeout that found nothing but a held MAV_MISSION_ERROR; True once that has
        gone on for :attr:`ERROR_TIMEOUTS` timeouts and :attr:`ERROR_PATIENCE_S`."""
        now = self.clock.now()
        if self._errors_since is None:
            self._errors_since = now
        self._error_timeouts += 1
        return (self._error_timeouts >= self.ERROR_TIMEOUTS
                and now - self._errors_since >= self.ERROR_PATIENCE_S)

    def expire(self) -> None:
        """One resend timeout passed without the answer."""
        self.stats.resends += 1
        self.rtt.expired()

    @property
    def elapsed_s(self) -> float:
        return self.clock.now() - self.started_at

    def is_for_us(self, msg: Message) -> bool:
        if self.target.system and msg.get_srcSystem() != self.target.system:
            return False
        if self.target.component and msg.get_srcComponent() != self.target.component:
            return False
        if getattr(msg, "target_system", 0) not in (0, self.own_system):
            return False
        if getattr(msg, "target_component", 0) not in (0, self.own_component):
            return False
        return int(getattr(msg, "mission_type", 0)) == self.mission_type

    def handle(self, msg: Message) -> None:
        if self.done:
            return
        handler = self.handlers.get(msg.get_type())
        if handler is None:
            return
        if not self.is_for_us(msg):
            self.stats.ignored += 1
            return
        self.heard_at = self.clock.now()
        handler(msg)

    def poll(self) -> None:
        if self.done:
            return
        now = self.clock.now()
        if now >= self.give_up_at:
            self.fail(self.overdue(), self.failed_step())
        elif now >= self.heard_at + self.settings.stall_timeout_s:
            self.fail(self.stalled(), self.failed_step())
        elif now >= self.timer:
            self.on_timeout()

    def failed_step(self) -> enum.Enum:
        return type(self.step)["FAILED"]

    def ack_result(self, msg: Message) -> tuple[int, str]:
        code = int(msg.type)
        return code, result_name(code)


@dataclass(frozen=True)
class _Sent:
    """An item's sends in this pass: the first, how many, the last, and whether the first went
    out as the item requested (else it was sent ahead)."""

    first_at: float
    times: int
    last_at: float
    head: bool


class UploadStep(enum.Enum):
    SEND_COUNT = "send_count"
    WRITE_PARTIAL = "write_partial"
    SEND_ITEMS = "send_items"
    AWAIT_ACK = "await_ack"
    DONE = "done"
    FAILED = "failed"


class UploadOperation(Operation):
    """MISSION_COUNT -> answer MISSION_REQUEST_INT / MISSION_REQUEST with MISSION_ITEM_INT ->
    MISSION_ACK.

    * A request for the seq last requested is the vehicle re-asking: the item is re-sent.
    * A request for seq 0 after later ones is the vehicle starting over (ArduPilot restarts its
      receive on a repeated MISSION_COUNT, which duplication or reordering on the link delivers
      late): it is followed from 0. A request for another lower seq is stale (reordered or
      duplicated) and one beyond the highest requested + 1 a protocol error: both are ignored.
    * On a timeout in the middle of the items the item last requested is re-sent together with
      the one after it: if the item got through and only the vehicle's request was lost, the
      vehicle (ArduPilot, PX4: each takes whatever item it expects next) takes the next item at
      once instead of after its own re-request timer (ArduPilot: 1 s), and an item it does not
      expect costs a non-fatal INVALID_SEQUENCE ack (ArduPilot) or nothing (PX4).
    * After the last item, a timeout re-sends it: PX4 re-acks it ACCEPTED (a lost final ACK);
      ArduPilot, done receiving, acks it MAV_MISSION_ERROR, which starts the upload over (the
      only way to get its ACK again).
    * MAV_MISSION_INVALID_SEQUENCE acks are not fatal (ArduPilot sends them and goes on).
      MAV_MISSION_ERROR in the middle of the items is held back: PX4 sends it for a COUNT that
      arrives mid-transfer ("busy") and goes on, and for an item that arrives after it dropped
      the transfer; a request in between forgets it, a timeout after it starts over. A vehicle
      that answers COUNT after COUNT with it, never asking for an item, is refusing: the upload
      fails with it by name.
    * MAV_MISSION_OPERATION_CANCELLED (ArduPilot's "Mission upload timeout") starts over.
    * A vehicle silent for :attr:`restart_silence_s` in the middle of the items or after the
      last one (it may have dropped the transfer: PX4 after 5 s, without a word) is sent the
      COUNT again.
    * Any other result but ACCEPTED ends the upload at once, reported by name. ACCEPTED counts
      only once the last item of this pass has been sent (else it is a stale ack).
    * The upload fails when the vehicle makes no progress (a request for a seq beyond any in
      this pass, or the ACK) for ``stall_timeout_s``, or when it runs past its deadline.
    """

    name = "upload"
    #: Passes that end in MAV_MISSION_ERROR at the same item before the error is final.
    REPEATED_ERRORS = 3

    def __init__(self, items: list[MissionItem], send: Callable[[Message], None], clock: Clock,
                 target: Target, **kwargs: Any) -> None:
        super().__init__(send, clock, target, **kwargs)
        self.items = items
        self.count = len(items)
        self.requested = -1           # the seq the vehicle asked for last in this pass
        self.pass_highest = -1        # the highest seq it asked for in this pass
        self.highest = -1             # the highest seq it has ever asked for
        self.sent_highest = -1        # the highest seq sent in this pass
        self.pass_started_at = self.started_at
        self.last_item_sent = False   # the final item went out in this pass
        self.asked_last = False       # ... and then alone, to a vehicle no longer receiving
        self.restarts = 0             # passes begun by us after the first
        self.vehicle_restarts = 0     # requests for seq 0 after later ones
        self.cancelled = 0            # MAV_MISSION_OPERATION_CANCELLED acks taken
        self.held_error: str | None = None
        self.resume_at = -1           # where the pass before stopped (see resume)
        self.partial_from = -1        # the first item of a partial write (see write_partial)
        self.partial_writes = 0
        self.error_passes: dict[int, int] = {}   # seq -> passes that ended in a held error
        self.result: str | None = None
        self.window = self.settings.upload_window
        self._count_sent: tuple[float, int] = (0.0, 0)    # (first sent at, times sent)
        self._item_sent: dict[int, _Sent] = {}
        self.queue: list[int] = []    # items to send, paced (see RoundTripTimer.pacing_s)
        self.next_send_at = -math.inf
        self.handlers = {"MISSION_REQUEST": self.on_request, "MISSION_REQUEST_INT": self.on_request,
                         "MISSION_ACK": self.on_ack}

    def initial_step(self) -> enum.Enum:
        return UploadStep.SEND_COUNT

    def start(self) -> None:
        self.begin(self.count)
        self.pass_started_at = self.started_at
        self.step = UploadStep.SEND_COUNT
        self.send_count()
        self.report(0, self.count)

    def send_count(self) -> None:
        at, times = self._count_sent
        self._count_sent = (self.clock.now() if times == 0 else at, times + 1)
        self.send_control(count_message(self.target.system, self.target.component, self.count,
                                self.mission_type))
        self.arm()

    def send_item(self, seq: int) -> None:
        now = self.clock.now()
        sent = self._item_sent.get(seq)
        self._item_sent[seq] = _Sent(now, 1, now, seq == self.requested) if sent is None \
            else _Sent(sent.first_at, sent.times + 1, now, sent.head)
        self.send(item_message(self.items[seq], self.target.system, self.target.component))
        self.sent_highest = max(self.sent_highest, seq)
        if seq == self.count - 1:
            self.last_item_sent = True

    def send_items(self, seqs: range | list[int]) -> None:
        """Queue items (in order, once each) and send what is due."""
        self.queue = [s for s in self.queue if s >= self.requested]
        for seq in seqs:
            if seq not in self.queue:
                self.queue.append(seq)
        self.flush()

    def flush(self) -> None:
        gap = self.rtt.pacing_s() if self.window > 1 else 0.0
        now = self.clock.now()
        while self.queue and now >= self.next_send_at:
            self.send_item(self.queue.pop(0))
            self.next_send_at = now + gap

    @property
    def deadline(self) -> float:
        due = super().deadline
        return min(due, self.next_send_at) if self.queue and not self.done else due

    def poll(self) -> None:
        super().poll()
        if not self.done:
            self.flush()

    @property
    def partial(self) -> bool:
        """The vehicle may now hold part of a new mission (it started taking items)."""
        return self.highest >= 0 or self.restarts > 0

    @property
    def restart_silence_s(self) -> float:
        """How long a vehicle in the middle of a transfer may say nothing before it is taken to
        have dropped it (a live one re-requests every 0.25 s, PX4, to 1 s, ArduPilot)."""
        return max(5.0, 8 * self.rtt.base_timeout())

    def _sample(self, sent: _Sent | None) -> None:
        """The request for the item after one sent once: a round trip. The vehicle took that
        one transmission as it arrived (one that comes out of turn is dropped, and asked for
        again), and asked for the next at once. (One sent again is ambiguous, Karn's rule.)"""
        if sent is not None and sent.times == 1:
            self.rtt.sample(self.clock.now() - sent.first_at)

    def on_request(self, msg: Message) -> None:
        seq = int(msg.seq)
        if seq >= self.count or seq > max(self.highest, self.sent_highest) + 1:
            self.stats.ignored += 1
            return
        repeated = seq == self.requested
        if repeated:
            self.stats.duplicate_requests += 1
        elif seq == 0 and self.requested > 0:
            self.vehicle_restarts += 1     # the vehicle started over (or a stale first request)
            self.pass_highest = self.sent_highest = -1
            self.last_item_sent = self.asked_last = False
            self._item_sent.clear()
            self.queue.clear()
        elif seq < self.requested:
            self.stats.ignored += 1        # stale: reordered or duplicated
            return
        if seq > self.pass_highest:
            if seq > 0:
                self._sample(self._item_sent.get(seq - 1))
            elif self.requested < 0:
                at, times = self._count_sent
                if times == 1:
                    self.rtt.sample(self.clock.now() - at)
            self.pass_highest = seq
            self.progress_made()
        self.requested = seq
        self.highest = max(self.highest, seq)
        self.held_error = None             # the vehicle carries on
        self.step = UploadStep.SEND_ITEMS if seq < self.count - 1 else UploadStep.AWAIT_ACK
        # the item asked for goes out; one sent ahead is on its way, and goes again only when
        # the vehicle asks for it a second time, a round trip after it went
        sent = self._item_sent.get(seq)
        if (sent is None or self.window == 1 or (
                repeated and self.clock.now() - sent.last_at >= (self.rtt.srtt or 0.0))):
            self.send_items([seq])
        ahead = range(seq + 1, min(seq + self.window, self.count))
        self.send_items([s for s in ahead if s not in self._item_sent])
        self.arm()
        self.report(seq, self.count)

    def on_ack(self, msg: Message) -> None:
        code, name = self.ack_result(msg)
        if code == MAV_MISSION_ACCEPTED:
            if self.count == 0 or self.last_item_sent:
                if self.count:
                    self._sample(self._item_sent.get(self.count - 1))
                self.result = name
                self.progress_made()
                self.succeed(UploadStep.DONE)
                self.report(self.count, self.count)
            else:
                self.stats.ignored += 1
            return
        if code == MAV_MISSION_INVALID_SEQUENCE:
            self.stats.nonfatal_acks += 1
            self.fast_resend()
            return
        if code == MAV_MISSION_DENIED and self.partial_writes and (
                self.step is not UploadStep.SEND_COUNT):
            # a repeated partial write while the vehicle takes the first (a late or resent
            # copy): ArduPilot denies that one and goes on with the first
            self.stats.nonfatal_acks += 1
            return
        if code == MAV_MISSION_OPERATION_CANCELLED:
            self.stats.nonfatal_acks += 1
            self.cancelled += 1
            self.start_over()
            return
        if code == MAV_MISSION_ERROR:
            self.stats.nonfatal_acks += 1
            if self.step is UploadStep.WRITE_PARTIAL:
                self.held_error = name     # a stray item's, or a refusal of the partial write
            elif self.last_item_sent and self.step is not UploadStep.SEND_COUNT:
                self.ask_last_item(name)   # done receiving: its ACK may have been lost
            elif self.step is UploadStep.SEND_COUNT and self.resume_at >= 0:
                self.resume()              # PX4, still receiving: "busy"
            elif self.step is UploadStep.SEND_COUNT:   # or a stray item's, from before
                self.held_error = name
                self.timer = min(self.timer, self.clock.now() + self.rtt.base_timeout())
            else:       # not receiving (or PX4 busy): look again after one round trip
                self.held_error = name
                self.timer = min(self.timer, self.clock.now() + self.rtt.base_timeout())
            return
        self.reject(name)

    def ask_last_item(self, error: str) -> None:
        """The vehicle is not receiving although it was sent every item: it may have taken them
        all and its ACK been lost. A vehicle that takes partial writes (ArduPilot, which sends
        its ACK once) rewrites what it has not confirmed (:meth:`write_partial`). Others get the
        last item alone: PX4 re-acks it ACCEPTED; one that errors it again is given one more
        round trip (for an ACCEPTED still on its way), then the upload starts over."""
        if self.settings.partial_write:
            self.write_partial()
            return
        if self.asked_last:
            self.held_error = error
            self.timer = min(self.timer, self.clock.now() + self.rtt.base_timeout())
            return
        self.asked_last = True
        self.held_error = None
        self.step = UploadStep.AWAIT_ACK
        self.queue.clear()
        self.send_items([self.count - 1])
        self.arm()

    def write_partial(self) -> None:
        """MISSION_WRITE_PARTIAL_LIST from the item the vehicle asked for last to the end: it
        has every item before that one (it asked for it), rewrites the rest (the same items) and
        acks ACCEPTED at the end, for the one exchange of a few items a lost final ACK costs
        instead of the whole upload again."""
        start = max(self.requested, 0)
        self.partial_from = start
        self.partial_writes += 1
        self.held_error = None
        self.last_item_sent = False
        self.queue.clear()
        self._item_sent.clear()
        self.sent_highest = self.count - 1
        self.requested = self.pass_highest = start - 1
        self.step = UploadStep.WRITE_PARTIAL
        self.send_partial_list()

    def send_partial_list(self) -> None:
        # one copy: ArduPilot denies a partial write that comes while one is being received
        self.send(write_partial_message(self.target.system, self.target.component,
                                        self.partial_from, self.count - 1, self.mission_type))
        self.arm()

    def fast_resend(self) -> None:
        """ArduPilot acks an item it did not expect with MAV_MISSION_INVALID_SEQUENCE: when that
        comes more than half a round trip after the item it wants last went out, an item sent
        ahead overtook it, and it was most likely lost. Go back to the item asked for now, as
        TCP's fast retransmit does on a duplicate ack, instead of at the timeout. (Waiting for a
        whole round trip instead was slower on the 30 %-loss bench link: a needless resend
        costs a few bytes, a lost item a round trip.)"""
        head = self._item_sent.get(self.requested)
        srtt = self.rtt.srtt
        if (self.step is not UploadStep.SEND_ITEMS or self.window == 1 or head is None
                or srtt is None or self.clock.now() - head.last_at < srtt / 2):
            return
        self.queue.clear()
        self.send_items(range(self.requested, min(self.requested + self.window, self.count)))
        self.arm()

    def reject(self, name: str) -> None:
        self.result = name
        where = f" at item {self.requested}" if self.requested >= 0 else ""
        tail = ("; the vehicle may now hold a partial mission" if self.partial else "")
        self.fail(TransferRejected(f"the vehicle rejected the upload with {name}{where}{tail}",
                                   result=name, partial=self.partial), UploadStep.FAILED)

    def resume(self) -> None:
        """Go back to the items of the pass before: a vehicle that answers a COUNT with
        MAV_MISSION_ERROR is still receiving (PX4: "busy"), and wants the item it last asked
        for or the one after it."""
        seq, self.resume_at = self.resume_at, -1
        self.requested = self.pass_highest = seq
        self.step = UploadStep.SEND_ITEMS if seq < self.count - 1 else UploadStep.AWAIT_ACK
        self.send_items(range(seq, min(seq + 2, self.count)))
        self.arm()

    def start_over(self) -> None:
        """Send the COUNT again: a vehicle that dropped or finished the transfer starts it
        afresh (one still in it re-requests where it is, starts over, or acks
        MAV_MISSION_ERROR and goes on)."""
        if self.requested >= 0 or self.last_item_sent or self.cancelled:
            self.restarts += 1
        self.resume_at = self.requested
        self.partial_from = -1
        self.requested = -1
        self.pass_highest = self.sent_highest = -1
        self.pass_started_at = self.clock.now()
        self.last_item_sent = self.asked_last = False
        self.held_error = None
        self._count_sent = (0.0, 0)
        self._item_sent.clear()
        self.queue.clear()
        self.step = UploadStep.SEND_COUNT
        self.send_count()

    def on_timeout(self) -> None:
        self.expire()
        silent = self.clock.now() - max(self.heard_at, self.pass_started_at) >= \
            self.restart_silence_s
        if self.step is UploadStep.WRITE_PARTIAL:
            if self.held_error is not None and self.error_persists():
                self.start_over()             # it will not take the partial write: all again
                return
            self.send_partial_list()
        elif self.step is UploadStep.SEND_COUNT:
            if self.held_error is not None:   # the COUNT drew MAV_MISSION_ERROR, not a request
                if self.error_persists():
                    self.reject(self.held_error)
                    return
                self.held_error = None
            self.send_count()
        elif self.held_error is not None and self.asked_last:
            self.start_over()
        elif self.held_error is not None:
            at = self.requested
            self.error_passes[at] = self.error_passes.get(at, 0) + 1
            if self.error_passes[at] >= self.REPEATED_ERRORS:
                self.reject(self.held_error)   # the vehicle fails at this item every time
            else:
                self.start_over()
        elif silent:
            self.start_over()
        elif self.step is UploadStep.SEND_ITEMS:   # go back to the item asked for
            self.queue.clear()
            span = max(self.window, 2)
            self.send_items(range(self.requested, min(self.requested + span, self.count)))
            self.arm()
        else:                   # AWAIT_ACK: PX4 re-acks a repeated last item
            self.queue.clear()
            self.send_items([self.count - 1])
            self.arm()

    def _where(self) -> str:
        restarts = f", {self.restarts} restarts" if self.restarts else ""
        return f"item {max(self.requested, 0)} of {self.count}{restarts}"

    def stalled(self) -> TransferError:
        waited = f"{self.settings.stall_timeout_s:g} s"
        if not self.partial and self.requested < 0:
            return TransferTimeout(f"the vehicle did not answer MISSION_COUNT ({waited})")
        if self.step is UploadStep.AWAIT_ACK and self.requested == self.count - 1:
            return TransferTimeout(
                f"no MISSION_ACK after the last item ({waited}): the vehicle may hold the whole "
                "mission or part of it", partial=True)
        return TransferTimeout(
            f"the vehicle stopped taking items at {self._where()} (nothing for {waited}); it "
            "may now hold a partial mission", partial=True)

    def overdue(self) -> TransferError:
        return TransferTimeout(
            f"the upload ran past its deadline of {self.settings.deadline_for(self.count):g} s "
            f"at {self._where()}; the vehicle may now hold a partial mission",
            partial=self.partial)


class DownloadStep(enum.Enum):
    REQUEST_LIST = "request_list"
    REQUEST_ITEMS = "request_items"
    DONE = "done"
    FAILED = "failed"


class DownloadOperation(Operation):
    """MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT / MISSION_ITEM_INT for each
    seq -> our MISSION_ACK(ACCEPTED).

    Up to ``settings.window`` item requests are in flight at once (ArduPilot answers each
    request on its own; PX4 only the one it expects, so its window is 1); items may arrive in
    any order and each missing one is asked for again on the resend timeout. MAV_MISSION_ERROR
    is held back as in an upload (PX4 sends it for a stray item from an earlier upload, "busy",
    and goes on) and reported by name only if the vehicle then stalls."""

    name = "download"

    def __init__(self, send: Callable[[Message], None], clock: Clock, target: Target,
                 **kwargs: Any) -> None:
        super().__init__(send, clock, target, **kwargs)
        self.count = -1
        self.received: dict[int, MissionItem] = {}
        self.outstanding: dict[int, tuple[float, int, float]] = {}  # seq -> first, times, last
        self.next_seq = 0
        self.held_error: str | None = None
        self._list_sent: tuple[float, int] = (0.0, 0)
        self.handlers = {"MISSION_COUNT": self.on_count, "MISSION_ITEM_INT": self.on_item,
                         "MISSION_ITEM": self.on_item, "MISSION_ACK": self.on_ack}

    @property
    def items(self) -> list[MissionItem]:
        return [self.received[k] for k in sorted(self.received)]

    def initial_step(self) -> enum.Enum:
        return DownloadStep.REQUEST_LIST

    def start(self) -> None:
        self.begin(0)
        self.send_request_list()

    def send_request_list(self) -> None:
        at, times = self._list_sent
        self._list_sent = (self.clock.now() if times == 0 else at, times + 1)
        self.send_control(request_list_message(self.target.system, self.target.component,
                                       self.mission_type))
        self.arm()

    def request(self, seq: int) -> None:
        now = self.clock.now()
        at, times, _last = self.outstanding.get(seq, (now, 0, now))
        self.outstanding[seq] = (at, times + 1, now)
        message = request_int_message(self.target.system, self.target.component, seq,
                                      self.mission_type)
        if times:
            self.send_control(message)   # asked again: its request or answer was lost
        else:
            self.send(message)

    def fill_window(self) -> None:
        while len(self.outstanding) < self.settings.window and self.next_seq < self.count:
            self.request(self.next_seq)
            self.next_seq += 1

    def finish(self) -> None:
        self.send(ack_message(self.target.system, self.target.component, MAV_MISSION_ACCEPTED,
                              self.mission_type))
        self.succeed(DownloadStep.DONE)
        self.report(self.count, self.count)

    def on_count(self, msg: Message) -> None:
        if self.step is not DownloadStep.REQUEST_LIST:
            self.stats.ignored += 1
            return
        at, times = self._list_sent
        if times == 1:
            self.rtt.sample(self.clock.now() - at)
        self.count = int(msg.count)
        self.give_up_at = self.started_at + self.settings.deadline_for(self.count)
        self.progress_made()
        self.held_error = None
        if self.count == 0:
            self.finish()
            return
        self.step = DownloadStep.REQUEST_ITEMS
        self.report(0, self.count)
        self.fill_window()
        self.arm()

    def on_item(self, msg: Message) -> None:
        seq = int(msg.seq)
        if (self.step is not DownloadStep.REQUEST_ITEMS or not 0 <= seq < self.count
                or seq in self.received):
            self.stats.ignored += 1
            return
        self.received[seq] = item_from_message(msg)
        asked = self.outstanding.pop(seq, None)
        if asked is not None and asked[1] == 1:
            self.rtt.sample(self.clock.now() - asked[0])
        self.progress_made()
        self.held_error = None
        if len(self.received) == self.count:
            self.finish()
            return
        self.report(len(self.received), self.count)
        self.ask_again_overdue()
        self.fill_window()
        self.arm()

    def ask_again_overdue(self) -> None:
        """An item arrived: ask again at once for those asked for more than a round trip and
        twice its variation ago (their request or answer was lost; on a radio that is half the
        exchanges) instead of waiting for the resend timeout, which is twice as much margin."""
        srtt = self.rtt.srtt
        if srtt is None or self.settings.window == 1:
            return
        overdue = srtt + 2 * self.rtt.rttvar
        now = self.clock.now()
        for seq, (_first, _times, last) in sorted(self.outstanding.items()):
            if now - last > overdue:
                self.request(seq)

    def on_ack(self, msg: Message) -> None:
        code, name = self.ack_result(msg)
        if code in (MAV_MISSION_ACCEPTED, MAV_MISSION_INVALID_SEQUENCE, MAV_MISSION_ERROR):
            self.stats.nonfatal_acks += 1
            if code == MAV_MISSION_ERROR:
                self.held_error = name
            return
        self.reject(name)

    def reject(self, name: str) -> None:
        self.fail(TransferRejected(f"the vehicle refused the download with {name}", result=name),
                  DownloadStep.FAILED)

    def on_timeout(self) -> None:
        self.expire()
        if self.held_error is not None and self.error_persists():
            self.reject(self.held_error)
            return
        if self.step is DownloadStep.REQUEST_LIST:
            self.send_request_list()
            return
        if not self.outstanding:   # an item arrived unasked meanwhile; ask for what is missing
            self.next_seq = min(k for k in range(self.count) if k not in self.received)
            self.fill_window()
        for seq in sorted(self.outstanding):
            self.request(seq)
        self.arm()

    def _what(self) -> str:
        if self.step is DownloadStep.REQUEST_LIST:
            return "MISSION_REQUEST_LIST"
        missing = min(k for k in range(self.count) if k not in self.received)
        return f"item {missing} of {self.count}"

    def stalled(self) -> TransferError:
        if self.held_error is not None:
            return TransferRejected(f"the vehicle refused the download with {self.held_error}",
                                    result=self.held_error)
        return TransferTimeout(f"the vehicle did not answer (download, {self._what()}, "
                               f"nothing for {self.settings.stall_timeout_s:g} s)")

    def overdue(self) -> TransferError:
        return TransferTimeout(f"the download ran past its deadline of "
                               f"{self.settings.deadline_for(max(self.count, 0)):g} s at "
                               f"{self._what()}")


class ClearStep(enum.Enum):
    SEND_CLEAR = "send_clear"
    DONE = "done"
    FAILED = "failed"


class ClearOperation(Operation):
    """MISSION_CLEAR_ALL -> MISSION_ACK. MAV_MISSION_ERROR is held back as elsewhere (see
    :meth:`Operation.error_persists`)."""

    name = "clear"

    def __init__(self, send: Callable[[Message], None], clock: Clock, target: Target,
                 **kwargs: Any) -> None:
        super().__init__(send, clock, target, **kwargs)
        self._sent: tuple[float, int] = (0.0, 0)
        self.held_error: str | None = None
        self.handlers = {"MISSION_ACK": self.on_ack}

    def initial_step(self) -> enum.Enum:
        return ClearStep.SEND_CLEAR

    def is_for_us(self, msg: Message) -> bool:
        if self.mission_type != MAV_MISSION_TYPE_ALL:
            return super().is_for_us(msg)
        wanted, self.mission_type = self.mission_type, int(getattr(msg, "mission_type", 0))
        try:  # an ack for "all types" may come back with any mission_type
            return super().is_for_us(msg)
        finally:
            self.mission_type = wanted

    def start(self) -> None:
        self.begin(0)
        self.send_clear()

    def send_clear(self) -> None:
        at, times = self._sent
        self._sent = (self.clock.now() if times == 0 else at, times + 1)
        self.send_control(clear_all_message(self.target.system, self.target.component,
                                    self.mission_type))
        self.arm()

    def on_ack(self, msg: Message) -> None:
        code, name = self.ack_result(msg)
        if code == MAV_MISSION_ACCEPTED:
            if self._sent[1] == 1:
                self.rtt.sample(self.clock.now() - self._sent[0])
            self.progress_made()
            self.succeed(ClearStep.DONE)
        elif code in (MAV_MISSION_ERROR, MAV_MISSION_INVALID_SEQUENCE):
            # ArduPilot's answer to a stray item of an upload that just ended, or a refusal
            # that comes again: final only once it is the answer to CLEAR_ALL after CLEAR_ALL
            self.held_error = name
            self.timer = min(self.timer, self.clock.now() + self.rtt.base_timeout())
        else:
            self.reject(name)

    def reject(self, name: str) -> None:
        self.fail(TransferRejected(f"the vehicle refused to clear: {name}", result=name),
                  ClearStep.FAILED)

    def on_timeout(self) -> None:
        self.expire()
        if self.held_error is not None:
            if self.error_persists():
                self.reject(self.held_error)
                return
            self.held_error = None
        self.send_clear()

    def stalled(self) -> TransferError:
        return TransferTimeout(f"the vehicle did not answer MISSION_CLEAR_ALL "
                               f"({self.settings.stall_timeout_s:g} s)")

    def overdue(self) -> TransferError:
        return self.stalled()


@dataclass
class Driver:
    """Runs operations over a link: feeds them messages and time, and keeps a ground-station
    heartbeat going (so that ``udpin`` peers learn where to answer)."""

    link: Link
    clock: Clock
    heartbeat: Callable[[], Message] | None = None
    heartbeat_interval_s: float = 1.0
    _next_heartbeat: float = 0.0

    def tick_heartbeat(self) -> None:
        if self.heartbeat is None:
            return
        now = self.clock.now()
        if now >= self._next_heartbeat:
            self.link.send(self.heartbeat())
            self._next_heartbeat = now + self.heartbeat_interval_s

    def run(self, op: Operation) -> None:
        """Until the operation is done; raises its error."""
        self.tick_heartbeat()
        op.start()
        while not op.done:
            op.poll()
            if op.done:
                break
            wait = max(0.0, op.deadline - self.clock.now())
            if self.heartbeat is not None:
                wait = min(wait, max(0.0, self._next_heartbeat - self.clock.now()))
            msg = self.link.recv(wait)
            if msg is not None:
                op.handle(msg)
            self.tick_heartbeat()
        if op.error is not None:
            raise op.error
