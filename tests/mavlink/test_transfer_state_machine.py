"""The transfer state machines with an injected link and clock: no sockets, no sleeps."""

from __future__ import annotations

import itertools
import math
import random
import statistics
from functools import partial
from typing import Any

import pytest
from mavlink_helpers import FakeClock, FakeLink, simple_items
from pymavlink.dialects.v20 import common as mavlink

from gcs_planner.errors import TransferRejected, TransferTimeout
from gcs_planner.mavlink import (
    ClearOperation,
    DownloadOperation,
    Driver,
    MissionClient,
    Target,
    TransferSettings,
    UploadOperation,
    compare_items,
)
from gcs_planner.mavlink.transfer import RoundTripTimer, UploadStep
from gcs_planner.mavlink.wire import RESULT_NAMES, item_message

GCS = (255, 190)
#: The defaults (a first resend timeout of 0.5 s, then the measured round trip), with one copy
#: of each message, so that every message sent can be named in order.
SETTINGS = TransferSettings(copies=1)
MAV_MISSION_ERROR = int(mavlink.MAV_MISSION_ERROR)
MAV_MISSION_OPERATION_CANCELLED = int(mavlink.MAV_MISSION_OPERATION_CANCELLED)


def request(seq: int, mission_type: int = 0, legacy: bool = False) -> Any:
    if legacy:
        return mavlink.MAVLink_mission_request_message(*GCS, seq, mission_type)
    return mavlink.MAVLink_mission_request_int_message(*GCS, seq, mission_type)


def ack(result: int = 0, mission_type: int = 0) -> Any:
    return mavlink.MAVLink_mission_ack_message(*GCS, result, mission_type)


class Vehicle:
    """A scripted vehicle: requests items in order, acks after the last; ``drop`` decides which
    of the ground station's messages are lost (by their index in the conversation); ``delay``
    is its answer's delay (the round trip). After the upload, a repeated last item is re-acked
    (``idle="reack"``, PX4), acked MAV_MISSION_ERROR (``"error"``, ArduPilot) or ignored."""

    def __init__(self, count_expected: int, *, legacy: bool = False, drop: set[int] | None = None,
                 final_ack: bool = True, idle: str = "reack", delay: float = 0.001) -> None:
        self.count = count_expected
        self.legacy = legacy
        self.drop = drop or set()
        self.final_ack = final_ack
        self.idle = idle
        self.delay = delay
        self.index = 0
        self.next = 0
        self.got: list[int] = []
        self.counts = 0

    def __call__(self, msg: Any, link: FakeLink) -> None:
        index, self.index = self.index, self.index + 1
        if msg.get_type() == "HEARTBEAT" or index in self.drop:
            return
        if msg.get_type() == "MISSION_COUNT":
            self.next = 0
            self.counts += 1
            link.reply(request(0, legacy=self.legacy), after=self.delay)
        elif msg.get_type() == "MISSION_ITEM_INT":
            if msg.seq != self.next:
                if self.next == self.count and msg.seq == self.count - 1:
                    if self.idle == "reack":
                        link.reply(ack(), after=self.delay)
                    elif self.idle == "error":
                        link.reply(ack(MAV_MISSION_ERROR), after=self.delay)
                return
            self.got.append(msg.seq)
            self.next += 1
            if self.next < self.count:
                link.reply(request(self.next, legacy=self.legacy), after=self.delay)
            elif self.final_ack:
                link.reply(ack(), after=self.delay)


def run_upload(n: int, vehicle: Any, clock: FakeClock, settings: TransferSettings = SETTINGS,
               **kw: Any) -> tuple[UploadOperation, FakeLink]:
    link = FakeLink(clock, vehicle)
    op = UploadOperation(simple_items(n), link.send, clock, Target(1, 1), settings=settings, **kw)
    Driver(link, clock).run(op)
    return op, link


def sent_seqs(link: FakeLink) -> list[int]:
    return [m.seq for m in link.sent if m.get_type() == "MISSION_ITEM_INT"]


# --- the resend timer ---

def test_the_resend_timeout_starts_at_half_a_second_before_any_round_trip_is_measured(
        ) -> None:
    assert RoundTripTimer(SETTINGS).timeout() == 0.5


def test_messages_that_stall_a_transfer_go_twice_on_a_long_or_unmeasured_link() -> None:
    timer = RoundTripTimer(TransferSettings())
    assert timer.copies() == 2
    timer.sample(0.2)
    assert timer.copies() == 2
    short = RoundTripTimer(TransferSettings())
    short.sample(0.002)
    assert short.copies() == 1


def test_a_doubled_count_and_request_list_reach_a_vehicle_through_a_lost_copy(
        clock: FakeClock) -> None:
    """Each copy is a fresh chance: the first COUNT is lost, its copy gets through."""
    op, link = run_upload(2, Vehicle(2, drop={0}), clock, settings=TransferSettings())
    assert op.finished and op.stats.resends == 0
    assert link.sent_types()[:2] == ["MISSION_COUNT", "MISSION_COUNT"]


def test_the_resend_timeout_follows_the_smoothed_round_trip_and_its_variation() -> None:
    timer = RoundTripTimer(SETTINGS)
    timer.sample(0.4)
    assert (timer.srtt, timer.rttvar) == (0.4, 0.2)
    assert timer.timeout() == pytest.approx(0.4 + 4 * 0.2)
    timer.sample(0.2)   # RFC 6298: rttvar = 3/4 rttvar + 1/4 |srtt - r|, srtt = 7/8 srtt + 1/8 r
    assert timer.rttvar == pytest.approx(0.75 * 0.2 + 0.25 * 0.2)
    assert timer.srtt == pytest.approx(0.875 * 0.4 + 0.125 * 0.2)
    assert timer.timeout() == pytest.approx(timer.srtt + 4 * timer.rttvar)


def test_the_resend_timeout_is_kept_within_its_bounds() -> None:
    timer = RoundTripTimer(SETTINGS)
    for _ in range(20):
        timer.sample(0.001)
    assert timer.timeout() == SETTINGS.min_timeout_s
    timer.sample(30.0)
    assert timer.timeout() == SETTINGS.max_timeout_s


def test_the_resend_timeout_doubles_once_after_three_timeouts_in_a_row() -> None:
    timer = RoundTripTimer(SETTINGS)
    timer.sample(0.3)
    base = timer.timeout()
    timer.expired()
    timer.expired()
    assert timer.timeout() == pytest.approx(base)   # a lossy radio fails exchanges twice
    timer.expired()
    assert timer.timeout() == pytest.approx(2 * base)
    timer.expired()
    assert timer.timeout() == pytest.approx(2 * base)
    timer.answered()
    assert timer.timeout() == pytest.approx(base)


# --- upload ---

def test_upload_sends_the_count_then_answers_each_request_with_its_item(clock: FakeClock) -> None:
    vehicle = Vehicle(3)
    op, link = run_upload(3, vehicle, clock)
    assert link.sent_types() == ["MISSION_COUNT"] + ["MISSION_ITEM_INT"] * 3
    assert vehicle.got == [0, 1, 2]
    assert op.step is UploadStep.DONE and op.result == "MAV_MISSION_ACCEPTED"
    count = link.sent[0]
    assert (count.target_system, count.target_component, count.count, count.mission_type) == (
        1, 1, 3, 0)


def test_upload_answers_legacy_mission_request_with_mission_item_int(clock: FakeClock) -> None:
    op, link = run_upload(3, Vehicle(3, legacy=True), clock)
    assert op.finished
    assert set(link.sent_types()[1:]) == {"MISSION_ITEM_INT"}


def test_upload_items_carry_every_field_exactly(clock: FakeClock) -> None:
    _op, link = run_upload(2, Vehicle(2), clock)
    sent = link.sent[1]
    item = simple_items(2)[0]
    assert (sent.seq, sent.frame, sent.command, sent.current, sent.autocontinue, sent.x, sent.y,
            sent.z, sent.param2, sent.mission_type) == (0, 3, 16, 1, 1, item.x, item.y, 20.0,
                                                        5.0, 0)
    assert math.isnan(sent.param4)


def test_upload_measures_the_round_trip_of_every_exchange_sent_once(clock: FakeClock) -> None:
    op, _link = run_upload(4, Vehicle(4, delay=0.3), clock)
    assert op.rtt.samples == 5   # COUNT -> request 0, each item -> the next request / the ACK
    assert op.rtt.srtt == pytest.approx(0.3)


def test_upload_resends_the_count_after_the_first_timeout_when_the_first_request_is_lost(
        clock: FakeClock) -> None:
    start = clock.now()
    op, link = run_upload(2, Vehicle(2, drop={0}), clock)
    assert op.finished
    assert link.sent_types()[:2] == ["MISSION_COUNT", "MISSION_COUNT"]
    assert clock.now() - start == pytest.approx(0.5, abs=0.01)
    assert op.stats.resends == 1


def test_upload_resends_after_the_measured_round_trip_not_a_fixed_timeout(
        clock: FakeClock) -> None:
    """Round trips of 0.3 s measured on the first exchanges set the timeout near 0.3 + 4 x
    variation; a lost item is re-sent after that, not after the first timeout of 1 s."""
    vehicle = Vehicle(6, delay=0.15, drop={4})    # item 3 is lost
    sent_at: dict[int, list[float]] = {}
    link = FakeLink(clock, vehicle)

    def send(msg: Any) -> None:
        if msg.get_type() == "MISSION_ITEM_INT":
            sent_at.setdefault(int(msg.seq), []).append(clock.now())
        link.send(msg)
    op = UploadOperation(simple_items(6), send, clock, Target(1, 1), settings=SETTINGS)
    Driver(link, clock).run(op)
    assert op.finished
    waited = sent_at[3][1] - sent_at[3][0]
    assert waited == pytest.approx(op.rtt.srtt + 4 * op.rtt.rttvar, abs=0.05)
    assert waited < 0.45


def test_upload_resends_the_item_and_the_one_after_it_on_a_timeout(clock: FakeClock) -> None:
    """Item 1 is lost: on the timeout it goes out again with item 2 right behind it, which the
    vehicle takes at once after item 1."""
    op, link = run_upload(3, Vehicle(3, drop={2}), clock)
    assert op.finished
    assert sent_seqs(link)[:4] == [0, 1, 1, 2]


def test_upload_does_not_wait_for_the_vehicle_to_re_request_when_its_request_was_lost(
        clock: FakeClock) -> None:
    """The vehicle took item 1 but its request for 2 was lost (here: its re-request timer is
    1 s, as ArduPilot's). The item sent behind the re-sent item 1 is the one it wants: it takes
    it and asks for 3, one resend timeout later, not a second later."""
    state = {"dropped": False}

    class LosesOneRequest(Vehicle):
        def __call__(self, msg: Any, link: FakeLink) -> None:
            if msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 1 and not state["dropped"]:
                state["dropped"] = True
                self.got.append(1)
                self.next = 2        # takes item 1; its request for 2 never arrives
                return
            super().__call__(msg, link)
    vehicle = LosesOneRequest(4, delay=0.05)
    start = clock.now()
    op, link = run_upload(4, vehicle, clock)
    assert op.finished and vehicle.got == [0, 1, 2, 3]
    assert sent_seqs(link)[:5] == [0, 1, 1, 2, 3]
    assert clock.now() - start < 0.8


def test_upload_answers_a_repeated_request_with_the_same_item_again(clock: FakeClock) -> None:
    items_seen = {"n": 0}

    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_COUNT":
            link.reply(request(0), after=0.001)
            link.reply(request(0), after=0.002)  # the vehicle re-asks (it lost our item)
        elif msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 0 and items_seen["n"] == 1:
            link.reply(request(1), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 1:
            link.reply(ack(), after=0.001)
        if msg.get_type() == "MISSION_ITEM_INT":
            items_seen["n"] += 1
    op, link = run_upload(2, vehicle, clock)
    assert op.finished
    assert sent_seqs(link) == [0, 0, 1]
    assert op.stats.duplicate_requests == 1


def test_upload_ignores_stale_requests_for_lower_seqs_other_than_0(clock: FakeClock) -> None:
    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_COUNT":
            link.reply(request(0), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT" and msg.seq < 3:
            link.reply(request(msg.seq + 1), after=0.001)
            if msg.seq == 1:
                link.reply(request(1), after=0.002)  # a late duplicate of the request for 1
        elif msg.get_type() == "MISSION_ITEM_INT":
            link.reply(ack(), after=0.001)
    op, link = run_upload(4, vehicle, clock)
    assert op.finished
    assert sent_seqs(link) == [0, 1, 2, 3]
    assert op.stats.ignored == 1


def test_upload_answers_a_late_copy_of_the_first_request_and_goes_on(clock: FakeClock) -> None:
    """A request for 0 after later ones may be the vehicle starting over, so item 0 goes out
    again; when it was only a stale copy, the vehicle ignores that item and asks for where it
    is, and the upload goes on from there."""
    answered = set()

    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_COUNT":
            link.reply(request(0), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT" and msg.seq not in answered:
            answered.add(msg.seq)
            if msg.seq == 2:
                link.reply(ack(), after=0.001)
                return
            link.reply(request(msg.seq + 1), after=0.001 if msg.seq == 0 else 0.005)
            if msg.seq == 0:
                link.reply(request(0), after=0.002)  # a late copy of the first request
    op, link = run_upload(3, vehicle, clock)
    assert op.finished and op.vehicle_restarts == 1
    assert sent_seqs(link) == [0, 1, 0, 2]


def test_upload_ignores_requests_that_skip_ahead(clock: FakeClock) -> None:
    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_COUNT":
            link.reply(request(2), after=0.001)  # bogus
            link.reply(request(0), after=0.002)
        elif msg.get_type() == "MISSION_ITEM_INT" and msg.seq < 2:
            link.reply(request(msg.seq + 1), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT":
            link.reply(ack(), after=0.001)
    op, link = run_upload(3, vehicle, clock)
    assert sent_seqs(link) == [0, 1, 2]
    assert op.finished


def test_upload_ignores_an_accepted_ack_before_the_last_item(clock: FakeClock) -> None:
    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_COUNT":
            link.reply(ack(), after=0.001)  # stale, from an earlier transfer
            link.reply(request(0), after=0.002)
        elif msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 0:
            link.reply(request(1), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT":
            link.reply(ack(), after=0.001)
    op, link = run_upload(2, vehicle, clock)
    assert op.finished and sent_seqs(link) == [0, 1]


def test_upload_treats_invalid_sequence_acks_as_not_fatal(clock: FakeClock) -> None:
    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_COUNT":
            link.reply(request(0), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 0:
            link.reply(ack(int(mavlink.MAV_MISSION_INVALID_SEQUENCE)), after=0.001)
            link.reply(request(1), after=0.002)
        elif msg.get_type() == "MISSION_ITEM_INT":
            link.reply(ack(), after=0.001)
    op, _ = run_upload(2, vehicle, clock)
    assert op.finished and op.stats.nonfatal_acks == 1


#: All but ACCEPTED, ERROR (held back), INVALID_SEQUENCE and OPERATION_CANCELLED (started
#: over: see the tests below) end an upload.
FATAL = sorted(code for code in RESULT_NAMES if code not in (0, 1, 13, 15))


@pytest.mark.parametrize("code", FATAL, ids=[RESULT_NAMES[c] for c in FATAL])
def test_upload_reports_every_mission_result_by_name(clock: FakeClock, code: int) -> None:
    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_COUNT":
            link.reply(request(0), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 0:
            link.reply(request(1), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT":
            link.reply(ack(code), after=0.001)
    with pytest.raises(TransferRejected) as info:
        run_upload(3, vehicle, clock)
    assert info.value.result == RESULT_NAMES[code]
    assert RESULT_NAMES[code] in str(info.value) and "item 1" in str(info.value)
    assert info.value.partial


def test_upload_survives_a_lost_final_ack_by_resending_the_last_item(clock: FakeClock) -> None:
    vehicle = Vehicle(2, final_ack=False)  # the ACK after the last item is lost; a re-ack comes
    op, link = run_upload(2, vehicle, clock)
    assert op.finished and op.restarts == 0
    assert sent_seqs(link) == [0, 1, 1]


def test_upload_starts_over_when_the_vehicle_answers_the_repeated_last_item_with_an_error(
        clock: FakeClock) -> None:
    """ArduPilot sends its ACK once; done receiving, it acks a repeated last item with
    MAV_MISSION_ERROR. The uploader asks once more with the last item alone (PX4 would re-ack
    it), and on the second error starts over: the only way to ArduPilot's ACK."""
    state = {"passes": 0, "done": False}

    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_COUNT":
            state["passes"] += 1
            state["done"] = False
            link.reply(request(0), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 0 and not state["done"]:
            link.reply(request(1), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 1:
            if state["done"]:
                link.reply(ack(MAV_MISSION_ERROR), after=0.001)   # not receiving
            else:
                state["done"] = True
                if state["passes"] == 2:   # the first pass's ACK is lost
                    link.reply(ack(), after=0.001)
    start = clock.now()
    op, link = run_upload(2, vehicle, clock)
    assert op.finished and op.restarts == 1 and state["passes"] == 2
    assert sent_seqs(link) == [0, 1, 1, 1, 0, 1]
    assert clock.now() - start < 1.0


def test_upload_recovers_a_lost_final_ack_from_ardupilot_with_a_partial_write(
        clock: FakeClock) -> None:
    """ArduPilot acks a repeated last item MAV_MISSION_ERROR (its ACK went once, and was lost);
    with partial writes the uploader rewrites the items it has not seen confirmed, here the
    last one, and takes that transfer's ACCEPTED instead of uploading everything again."""
    state = {"done": False, "partial": None}

    def vehicle(msg: Any, link: FakeLink) -> None:
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            link.reply(request(0), after=0.001)
        elif kind == "MISSION_WRITE_PARTIAL_LIST":
            state["partial"] = (msg.start_index, msg.end_index)
            state["done"] = False
            link.reply(request(int(msg.start_index)), after=0.001)
        elif kind == "MISSION_ITEM_INT" and state["done"]:
            link.reply(ack(MAV_MISSION_ERROR), after=0.001)      # not receiving
        elif kind == "MISSION_ITEM_INT" and msg.seq < 3:
            link.reply(request(msg.seq + 1), after=0.001)
        elif kind == "MISSION_ITEM_INT":
            state["done"] = True
            if state["partial"] is not None:          # the first pass's ACK is lost
                link.reply(ack(), after=0.001)
    op, link = run_upload(4, vehicle, clock,
                          settings=TransferSettings(copies=1, partial_write=True))
    assert op.finished and op.restarts == 0 and op.partial_writes == 1
    assert state["partial"] == (3, 3)
    assert link.sent_types().count("MISSION_COUNT") == 1


def test_upload_starts_over_when_the_vehicle_says_nothing_after_the_last_item(
        clock: FakeClock) -> None:
    state = {"passes": 0}

    def vehicle(msg: Any, link: FakeLink) -> None:  # never re-acks; acks only its 2nd pass
        if msg.get_type() == "MISSION_COUNT":
            state["passes"] += 1
            link.reply(request(0), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 0:
            link.reply(request(1), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT" and state["passes"] == 2:
            link.reply(ack(), after=0.001)
    start = clock.now()
    op, link = run_upload(2, vehicle, clock)
    assert op.finished and op.restarts == 1
    assert link.sent_types()[-3:] == ["MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM_INT"]
    assert clock.now() - start == pytest.approx(op.restart_silence_s, abs=0.5)


def test_upload_starts_over_when_the_vehicle_cancels_the_transfer(clock: FakeClock) -> None:
    """ArduPilot cancels a receive that got no item for 8 s (MAV_MISSION_OPERATION_CANCELLED);
    the uploader starts it over at once and finishes."""
    state = {"cancelled": False}

    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_COUNT":
            link.reply(request(0), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 1 and not state["cancelled"]:
            state["cancelled"] = True
            link.reply(ack(MAV_MISSION_OPERATION_CANCELLED), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT" and msg.seq < 2:
            link.reply(request(msg.seq + 1), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT":
            link.reply(ack(), after=0.001)
    start = clock.now()
    op, link = run_upload(3, vehicle, clock)
    assert op.finished and op.cancelled == 1 and op.restarts == 1
    assert sent_seqs(link) == [0, 1, 0, 1, 2]
    assert clock.now() - start < 0.1


def test_upload_gives_up_on_a_silent_vehicle_after_the_stall_timeout(clock: FakeClock) -> None:
    start = clock.now()
    with pytest.raises(TransferTimeout, match=r"did not answer MISSION_COUNT \(10 s\)") as info:
        _op, _link = run_upload(2, lambda msg, link: None, clock)
    assert clock.now() - start == pytest.approx(10.0, abs=0.01)
    assert not info.value.partial


def test_upload_resends_to_a_silent_vehicle_until_the_stall_timeout(
        clock: FakeClock) -> None:
    link = FakeLink(clock, lambda msg, lk: None)
    counts: list[float] = []
    op = UploadOperation(simple_items(2), lambda m: (counts.append(clock.now()), link.send(m)),
                         clock, Target(1, 1), settings=SETTINGS)
    with pytest.raises(TransferTimeout):
        Driver(link, clock).run(op)
    gaps = [b - a for a, b in itertools.pairwise(counts)]
    assert gaps == pytest.approx([0.5, 0.5, 0.5] + [1.0] * 8)   # then the stall timeout


def test_upload_keeps_going_while_it_progresses_and_stops_at_its_deadline(
        clock: FakeClock) -> None:
    """A vehicle that takes an item every 3 s never stalls (10 s), but the upload gives up at
    its deadline and says where it was."""
    op_settings = TransferSettings(deadline_s=20.0)
    with pytest.raises(TransferTimeout, match=r"deadline of 20 s at item \d of 12") as info:
        run_upload(12, Vehicle(12, delay=3.0), clock, settings=op_settings)
    assert info.value.partial


def test_upload_that_stalls_midway_says_the_mission_may_be_partial(clock: FakeClock) -> None:
    vehicle = Vehicle(3, drop=set(range(2, 10**6)))
    with pytest.raises(TransferTimeout, match="partial") as info:
        run_upload(3, vehicle, clock)
    assert info.value.partial


def test_upload_ignores_messages_for_another_mission_type_or_partner(clock: FakeClock) -> None:
    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_COUNT":
            link.reply(request(0, mission_type=1), after=0.001)      # a fence transfer
            link.reply(request(0), after=0.002, src=(2, 1))           # another vehicle
            link.reply(mavlink.MAVLink_mission_request_int_message(9, 9, 0, 0), after=0.003)
            link.reply(request(0), after=0.004)
        elif msg.get_type() == "MISSION_ITEM_INT":
            link.reply(ack(), after=0.001)
    op, link = run_upload(1, vehicle, clock)
    assert op.finished and op.stats.ignored == 3
    assert sent_seqs(link) == [0]


def test_upload_of_zero_items_finishes_on_the_ack(clock: FakeClock) -> None:
    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_COUNT":
            link.reply(ack(), after=0.001)
    op, link = run_upload(0, vehicle, clock)
    assert op.finished and link.sent_types() == ["MISSION_COUNT"]


def test_upload_reports_progress(clock: FakeClock) -> None:
    seen: list[tuple[str, int, int]] = []
    run_upload(3, Vehicle(3), clock, progress=lambda p: seen.append((p.step, p.done, p.total)))
    assert seen[0] == ("send_count", 0, 3) and seen[-1] == ("done", 3, 3)
    assert [d for _, d, _ in seen] == [0, 0, 1, 2, 3]


# --- download ---

def item_reply(item: Any) -> Any:
    return item_message(item, *GCS)


def run_download(vehicle: Any, clock: FakeClock, window: int = 1
                 ) -> tuple[DownloadOperation, FakeLink]:
    link = FakeLink(clock, vehicle)
    op = DownloadOperation(link.send, clock, Target(1, 1),
                           settings=TransferSettings(window=window, copies=1))
    Driver(link, clock).run(op)
    return op, link


def answering(items: list[Any], *, lose: set[int] | None = None, delay: float = 0.001) -> Any:
    """A vehicle that answers every request (ArduPilot); the first answer for each seq in
    ``lose`` is lost."""
    lost = set(lose or ())

    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_REQUEST_LIST":
            link.reply(mavlink.MAVLink_mission_count_message(*GCS, len(items), 0), after=delay)
        elif msg.get_type() == "MISSION_REQUEST_INT":
            if msg.seq in lost:
                lost.discard(msg.seq)
                return
            link.reply(item_reply(items[msg.seq]), after=delay)
    return vehicle


def test_download_requests_each_item_and_acks_at_the_end(clock: FakeClock) -> None:
    items = simple_items(3)
    op, link = run_download(answering(items), clock)
    assert link.sent_types() == ["MISSION_REQUEST_LIST"] + ["MISSION_REQUEST_INT"] * 3 + [
        "MISSION_ACK"]
    assert compare_items(items, op.items, flavour=None) == []


def test_download_keeps_a_window_of_requests_in_flight(clock: FakeClock) -> None:
    items = simple_items(10)
    start = clock.now()
    op, link = run_download(answering(items, delay=0.1), clock, window=4)
    requests = [m.seq for m in link.sent if m.get_type() == "MISSION_REQUEST_INT"]
    assert requests == list(range(10))
    assert compare_items(items, op.items, flavour=None) == []
    # the list, then ten items four at a time: 1 + ceil(10 / 4) round trips of 0.1 s
    assert clock.now() - start == pytest.approx(0.1 * 4, abs=0.01)


def test_download_takes_items_in_any_order_and_re_requests_only_the_missing_ones(
        clock: FakeClock) -> None:
    items = simple_items(6)
    op, link = run_download(answering(items, lose={1, 4}), clock, window=6)
    requests = [m.seq for m in link.sent if m.get_type() == "MISSION_REQUEST_INT"]
    assert requests == [0, 1, 2, 3, 4, 5, 1, 4]
    assert [it.seq for it in op.items] == list(range(6)) and op.stats.resends == 1


def test_download_ignores_duplicate_items(clock: FakeClock) -> None:
    items = simple_items(3)
    state = {"first": True}

    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_REQUEST_LIST":
            link.reply(mavlink.MAVLink_mission_count_message(*GCS, 3, 0), after=0.001)
        elif msg.get_type() == "MISSION_REQUEST_INT":
            if msg.seq == 1 and state["first"]:
                state["first"] = False
                link.reply(item_reply(items[0]), after=0.001)  # a duplicate of item 0
                return
            link.reply(item_reply(items[msg.seq]), after=0.001)
    op, link = run_download(vehicle, clock)
    assert [m.seq for m in link.sent if m.get_type() == "MISSION_REQUEST_INT"] == [0, 1, 1, 2]
    assert len(op.items) == 3 and op.stats.ignored == 1


def test_download_of_an_empty_mission_acks_at_once(clock: FakeClock) -> None:
    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_REQUEST_LIST":
            link.reply(mavlink.MAVLink_mission_count_message(*GCS, 0, 0), after=0.001)
    op, link = run_download(vehicle, clock)
    assert op.items == [] and link.sent_types() == ["MISSION_REQUEST_LIST", "MISSION_ACK"]


def test_download_reports_a_refusal_by_name(clock: FakeClock) -> None:
    def vehicle(msg: Any, link: FakeLink) -> None:
        link.reply(ack(int(mavlink.MAV_MISSION_DENIED)), after=0.001)
    with pytest.raises(TransferRejected, match="MAV_MISSION_DENIED"):
        run_download(vehicle, clock)


def test_download_from_a_silent_vehicle_gives_up_after_the_stall_timeout(
        clock: FakeClock) -> None:
    start = clock.now()
    with pytest.raises(TransferTimeout, match=r"download, MISSION_REQUEST_LIST, nothing for 10"):
        run_download(lambda msg, link: None, clock)
    assert clock.now() - start == pytest.approx(10.0, abs=0.01)


# --- clear and connect ---

def test_clear_sends_clear_all_and_waits_for_the_ack(clock: FakeClock) -> None:
    sent = {"n": 0}

    def vehicle(msg: Any, link: FakeLink) -> None:
        if sent["n"]:  # the first CLEAR_ALL is lost
            link.reply(ack(mission_type=255), after=0.001)
        sent["n"] += 1
    link = FakeLink(clock, vehicle)
    op = ClearOperation(link.send, clock, Target(1, 1), mission_type=255, settings=SETTINGS)
    Driver(link, clock).run(op)
    assert op.finished and link.sent_types() == ["MISSION_CLEAR_ALL"] * 2


def heartbeat(mav_type: int, autopilot: int) -> Any:
    return mavlink.MAVLink_heartbeat_message(mav_type, autopilot, 0, 0, 3, 3)


def test_connect_takes_the_target_from_the_first_autopilot_heartbeat(clock: FakeClock) -> None:
    link = FakeLink(clock)
    link.reply(heartbeat(6, 8), after=0.1, src=(200, 190))   # another ground station
    link.reply(heartbeat(26, 8), after=0.2, src=(1, 154))   # a gimbal
    link.reply(heartbeat(2, 12), after=0.3, src=(7, 1))     # PX4
    vehicle = MissionClient(link, clock=clock, settings=SETTINGS).connect()
    assert (vehicle.system, vehicle.component, vehicle.flavour) == (7, 1, "px4")


def test_connect_times_out_after_the_stall_timeout_with_a_clear_message(
        clock: FakeClock) -> None:
    start = clock.now()
    link = FakeLink(clock)
    client = MissionClient(link, clock=clock, settings=TransferSettings(stall_timeout_s=1.0),
                           endpoint="udpout:127.0.0.1:9")
    with pytest.raises(TransferTimeout, match=r"no autopilot heartbeat on udpout:127.0.0.1:9 "
                                              r"within 1 s"):
        client.connect()
    assert clock.now() - start == pytest.approx(1.0, abs=0.01)
    assert link.sent_types() == []  # only heartbeats went out


# --- a vehicle with its own timers, as PX4 and ArduPilot receive an upload ---

class ModelVehicle:
    """The receive side of a vehicle, with its own re-request timer.

    * It requests the item it expects and re-requests it every ``interval`` s.
    * An out-of-sequence item is dropped (``out_of_sequence="ignore"``, PX4) or acked
      MAV_MISSION_INVALID_SEQUENCE (``"invalid_sequence_ack"``, ArduPilot).
    * A repeated MISSION_COUNT starts the receive over (``repeated_count="restart"``,
      ArduPilot), or (``"busy"``, PX4) re-requests item 0 if it has no item yet and else is
      acked MAV_MISSION_ERROR while the receive goes on.
    * With ``gives_up_after``, a receive that hears no item or COUNT for that long is dropped
      silently (PX4's operation timeout). Outside a receive, a repeat of the last item of a
      completed upload is re-acked ACCEPTED and any other item is acked MAV_MISSION_ERROR
      (``idle_items="error"``, PX4) or ignored (``"ignore"``).
    * ``late_count_after=k``: a second copy of the first COUNT (duplicated on the link and held
      back) arrives right after the vehicle took k items and requested the next.
    * ``outage=(start, end)`` (fake clock): every message either way is lost in that window.
    * ``faults=random.Random(seed)``: each message either way is lost with ``loss``, and
      duplicated with ``duplicate``, the copy held back 2-30 ms (so later ones overtake it).
    """

    def __init__(self, count: int, *, interval: float = 0.25, out_of_sequence: str = "ignore",
                 repeated_count: str = "restart", gives_up_after: float | None = None,
                 idle_items: str = "error", late_count_after: int | None = None,
                 outage: tuple[float, float] | None = None, faults: random.Random | None = None,
                 loss: float = 0.3, duplicate: float = 0.1) -> None:
        self.count = count
        self.interval = interval
        self.out_of_sequence = out_of_sequence
        self.repeated_count = repeated_count
        self.gives_up_after = gives_up_after
        self.idle_items = idle_items
        self.late_count_after = late_count_after
        self.outage = outage
        self.faults, self.loss, self.duplicate = faults, loss, duplicate
        self.receiving = False
        self.completed = False
        self.next = 0
        self.heard = 0.0
        self.generation = 0
        self.got: list[int] = []
        self.counts_taken = 0
        self.gave_up = 0

    def lost(self, link: FakeLink) -> bool:
        now = link.clock.now()
        if self.outage is not None and self.outage[0] <= now < self.outage[1]:
            return True
        return self.faults is not None and self.faults.random() < self.loss

    def late_copy(self) -> float | None:
        """How much later a duplicate arrives, or None (no duplicate)."""
        if self.faults is None or self.faults.random() >= self.duplicate:
            return None
        return self.faults.uniform(0.002, 0.03)

    def __call__(self, msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "HEARTBEAT" or self.lost(link):
            return
        later = self.late_copy()
        if later is not None:
            link.at(link.clock.now() + later, lambda lk: self.receive(msg, lk))
        self.receive(msg, link)

    def receive(self, msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_COUNT":
            self.on_count(link)
        elif msg.get_type() == "MISSION_ITEM_INT":
            self.on_item(int(msg.seq), link)

    def send(self, msg: Any, link: FakeLink) -> None:
        if not self.lost(link):
            link.reply(msg, after=0.001)
            later = self.late_copy()
            if later is not None:
                link.reply(msg, after=0.001 + later)

    def on_count(self, link: FakeLink) -> None:
        self.heard = link.clock.now()
        if self.receiving and self.repeated_count == "busy":
            if self.next > 0:
                self.send(ack(MAV_MISSION_ERROR), link)
            else:
                self.request(link)
            return
        self.counts_taken += 1
        self.receiving, self.completed, self.next = True, False, 0
        self.request(link)

    def on_item(self, seq: int, link: FakeLink) -> None:
        if not self.receiving:
            if self.completed and seq == self.count - 1:
                self.send(ack(), link)
            elif self.idle_items == "error":
                self.send(ack(MAV_MISSION_ERROR), link)
            return
        if self.repeated_count == "busy":
            self.heard = link.clock.now()   # PX4: any item of the transfer counts as heard
        if seq != self.next:
            if self.out_of_sequence == "invalid_sequence_ack":
                self.send(ack(int(mavlink.MAV_MISSION_INVALID_SEQUENCE)), link)
            return
        self.got.append(seq)
        self.heard = link.clock.now()
        self.next += 1
        if self.next == self.count:
            self.receiving, self.completed = False, True
            self.send(ack(), link)
            return
        self.request(link)
        if self.late_count_after == self.next:
            self.late_count_after = None
            self.on_count(link)

    def request(self, link: FakeLink) -> None:
        self.generation += 1
        generation = self.generation
        self.send(request(self.next), link)
        link.at(link.clock.now() + self.interval, partial(self.re_request, generation=generation))

    def re_request(self, link: FakeLink, *, generation: int) -> None:
        if generation != self.generation or not self.receiving:
            return
        if (self.gives_up_after is not None
                and link.clock.now() - self.heard > self.gives_up_after):
            self.receiving = False
            self.gave_up += 1
            return
        self.request(link)


@pytest.mark.parametrize("out_of_sequence", ["ignore", "invalid_sequence_ack"])
def test_upload_follows_a_vehicle_that_starts_over_when_a_duplicate_count_arrives_late(
        clock: FakeClock, out_of_sequence: str) -> None:
    """The bench failure "stopped requesting items after item 8 of 25 (0.15 s x 31)": a copy
    of the MISSION_COUNT, duplicated and held back on the link, reached the vehicle after it
    had taken items; the vehicle started its receive over and asked for item 0 again and
    again, and the uploader took those requests for stale ones, ignored them and re-sent its
    item until the retries ran out. Now it follows the vehicle from 0, without a timeout."""
    vehicle = ModelVehicle(5, late_count_after=2, out_of_sequence=out_of_sequence)
    start = clock.now()
    op, link = run_upload(5, vehicle, clock)
    assert op.finished and op.result == "MAV_MISSION_ACCEPTED"
    assert vehicle.counts_taken == 2 and vehicle.got == [0, 1, 0, 1, 2, 3, 4]
    assert op.vehicle_restarts == 1 and op.stats.resends == 0
    assert clock.now() - start < 0.1
    assert link.sent_types().count("MISSION_COUNT") == 1


def test_upload_goes_on_when_px4_acks_a_late_duplicate_count_with_mission_error(
        clock: FakeClock) -> None:
    """PX4 does not start over on a COUNT mid-transfer: it acks MAV_MISSION_ERROR ("busy")
    and goes on, so that error must not end the upload."""
    vehicle = ModelVehicle(5, late_count_after=2, repeated_count="busy")
    op, _link = run_upload(5, vehicle, clock)
    assert op.finished and op.result == "MAV_MISSION_ACCEPTED"
    assert vehicle.got == [0, 1, 2, 3, 4] and op.stats.nonfatal_acks == 1
    assert op.stats.resends == 0


@pytest.mark.parametrize("idle_items", ["error", "ignore"])
def test_upload_starts_over_with_the_count_when_the_vehicle_silently_drops_the_transfer(
        clock: FakeClock, idle_items: str) -> None:
    """The link goes dead after item 2 for longer than the vehicle's own transfer timeout
    (PX4: 5 s, shortened here), so the vehicle drops its receive without a word. The uploader
    re-sends item 2 (and 3 behind it); the vehicle, now idle, acks them MAV_MISSION_ERROR (then
    the next timeout starts over) or says nothing (then the uploader starts over once the
    vehicle has been silent for its restart silence); either way it sends the COUNT again
    instead of re-sending items until it stalls, and the vehicle takes the whole mission
    afresh."""
    vehicle = ModelVehicle(5, gives_up_after=1.0, repeated_count="busy", idle_items=idle_items)
    start = clock.now()
    vehicle.outage = (start + 0.0025, start + 1.2)  # from the request for 2 on
    op, _link = run_upload(5, vehicle, clock)
    assert op.finished and op.result == "MAV_MISSION_ACCEPTED"
    assert vehicle.gave_up == 1 and vehicle.counts_taken == 2
    assert vehicle.got == [0, 1, 0, 1, 2, 3, 4]
    assert op.restarts == 1
    assert clock.now() - start < (3.0 if idle_items == "error" else 6.0)


def test_upload_reports_a_mission_error_by_name_when_the_vehicle_fails_at_the_same_item(
        clock: FakeClock) -> None:
    def vehicle(msg: Any, link: FakeLink) -> None:  # fails to store item 1, every time
        if msg.get_type() == "MISSION_COUNT":
            link.reply(request(0), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 0:
            link.reply(request(1), after=0.001)
        elif msg.get_type() == "MISSION_ITEM_INT":
            link.reply(ack(MAV_MISSION_ERROR), after=0.001)
    with pytest.raises(TransferRejected) as info:
        _op, _ = run_upload(3, vehicle, clock)
    assert info.value.result == "MAV_MISSION_ERROR" and info.value.partial
    assert "MAV_MISSION_ERROR at item 1" in str(info.value)


def test_a_mission_error_on_every_count_is_reported_by_name(clock: FakeClock) -> None:
    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_COUNT":
            link.reply(ack(MAV_MISSION_ERROR), after=0.001)
    with pytest.raises(TransferRejected, match="MAV_MISSION_ERROR") as info:
        _op, _link = run_upload(3, vehicle, clock)
    assert not info.value.partial


@pytest.mark.parametrize("repeated_count", ["restart", "busy"])
def test_uploads_to_a_model_vehicle_through_30_percent_loss_and_late_duplicates_end_accepted(
        clock: FakeClock, repeated_count: str) -> None:
    """30 % loss each way, 10 % duplicates held back up to 30 ms, the default settings, seeded,
    on the fake clock, against each vehicle model with ArduPilot's 1 s re-request timer."""
    durations = []
    for seed in range(40):
        vehicle = ModelVehicle(8, interval=1.0, repeated_count=repeated_count,
                               gives_up_after=5.0, faults=random.Random(seed))
        start = clock.now()
        op, _link = run_upload(8, vehicle, clock)
        durations.append(clock.now() - start)
        assert op.finished and vehicle.completed and vehicle.got[-8:] == list(range(8)), seed
    assert statistics.median(durations) < 5.0


def test_download_goes_on_after_a_stray_mission_error(clock: FakeClock) -> None:
    items = simple_items(2)

    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_REQUEST_LIST":
            link.reply(mavlink.MAVLink_mission_count_message(*GCS, 2, 0), after=0.001)
        elif msg.get_type() == "MISSION_REQUEST_INT":
            if msg.seq == 0:   # PX4's answer to a late item of the upload before
                link.reply(ack(MAV_MISSION_ERROR), after=0.0005)
            link.reply(item_reply(items[msg.seq]), after=0.001)
    op, _link = run_download(vehicle, clock)
    assert op.finished and len(op.items) == 2 and op.stats.nonfatal_acks == 1


def test_download_reports_a_held_mission_error_by_name_if_the_vehicle_then_stalls(
        clock: FakeClock) -> None:
    def vehicle(msg: Any, link: FakeLink) -> None:
        if msg.get_type() == "MISSION_REQUEST_LIST":
            link.reply(mavlink.MAVLink_mission_count_message(*GCS, 2, 0), after=0.001)
        elif msg.get_type() == "MISSION_REQUEST_INT":
            link.reply(ack(MAV_MISSION_ERROR), after=0.001)
    with pytest.raises(TransferRejected, match="MAV_MISSION_ERROR"):
        run_download(vehicle, clock)
