"""param_client's retries and filtering, against a scripted vehicle on a lossy in-memory link.

The end-to-end behaviour against the real vehicle is in tests/e2e/test_param_client_vehicle.py; here the
link loses, reorders and mixes in messages the way a radio and a shared UDP port do.
"""

from __future__ import annotations

import struct
import time
from collections import deque
from types import SimpleNamespace

import pytest

from gcs_scripts import param_client
from gcs_scripts.mission_client import GcsError, mavlink
from gcs_scripts.param_client import ParamRefused

REAL32, INT32, INT8 = mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_INT8
PX4, ARDUPILOT = mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA


def float32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


def int32_bytes(value: int) -> float:
    """The float whose bytes are the int32 `value` (PX4's PARAM_VALUE of an INT32)."""
    return struct.unpack("<f", struct.pack("<i", value))[0]


def int32_of(param_value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", param_value))[0]


class ScriptedLink:
    """Stands in for a pymavlink master (`.mav.*_send`, `recv_match`, the `sysid_state` its
    HEARTBEATs fill) with vehicle 1's autopilot behind it: answers from `table`, refuses values
    above `max_value`, loses what it is told to. `types` gives a MAV_PARAM_TYPE per name (default
    REAL32), encoded as `autopilot` does: PX4 bytewise (refusing a PARAM_SET of another type
    silently), ArduPilot C-cast (any type read as the number)."""

    def __init__(self, table: dict[str, float], max_value: float = 100.0, param_error: bool = True,
                 types: dict[str, int] | None = None, autopilot: int = PX4):
        self.target_system, self.target_component = 1, 1
        self.sysid_state = {1: SimpleNamespace(mav_autopilot=autopilot)}
        self.autopilot, self.types = autopilot, dict(types or {})
        self.mav = self
        self.table = dict(table)
        self.names = list(table)
        self.max_value, self.param_error = max_value, param_error
        self.lose_in_list: set[int] = set()    # indices the list stream loses
        self.lose_reads_once: set[int] = set()  # indices whose first read by index is lost
        self.silent = False
        self.inbox: deque = deque()
        self.requests: list[tuple] = []
        self.clock: FakeMonotonic | None = None  # when set, waiting for a message moves it, not the wall

    # --- what the vehicle sends ------------------------------------------------------------
    def deliver(self, msg, system: int = 1, component: int = 1) -> None:
        """`msg` as it arrives off the wire, with a real MAVLink 2 header from (system, component)."""
        sender = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
        self.inbox.append(mavlink.MAVLink(None).decode(bytearray(msg.pack(sender))))

    def value_message(self, index: int, count: int | None = None):
        name = self.names[index]
        param_type, value = self.types.get(name, REAL32), self.table[name]
        if param_type == INT32 and self.autopilot == PX4:
            value = int32_bytes(value)
        return mavlink.MAVLink_param_value_message(name.encode(), value, param_type,
                                                   len(self.names) if count is None else count, index)

    # --- what the GCS sends (pymavlink's *_send signatures) ----------------------------------
    def param_request_list_send(self, target_system, target_component):
        self.requests.append(("list",))
        if not self.silent:
            for index in range(len(self.names)):
                if index not in self.lose_in_list:
                    self.deliver(self.value_message(index))

    def param_request_read_send(self, target_system, target_component, param_id, param_index):
        assert isinstance(param_id, bytes)  # pymavlink 2.4.50 splits it on b"\0"
        self.requests.append(("read", param_id.decode(), param_index))
        if self.silent:
            return
        if param_index >= 0:
            if param_index in self.lose_reads_once:
                self.lose_reads_once.discard(param_index)
            else:
                self.deliver(self.value_message(param_index))
        elif param_id.decode() in self.table:
            self.deliver(self.value_message(self.names.index(param_id.decode())))

    def param_set_send(self, target_system, target_component, param_id, param_value, param_type):
        name = param_id.decode()
        self.requests.append(("set", name, param_value, param_type))
        if name not in self.table:
            return
        declared = self.types.get(name, REAL32)
        if self.autopilot == PX4 and param_type != declared:
            return  # PX4: a type mismatch is not answered
        if declared == REAL32:
            param_value = float32(param_value)
        elif self.autopilot == PX4:
            param_value = int32_of(param_value)
        else:
            param_value = int(param_value)
        refused = param_value > self.max_value
        if not refused:
            self.table[name] = param_value
        self.deliver(self.value_message(self.names.index(name)))
        if refused and self.param_error:
            self.deliver(mavlink.MAVLink_param_error_message(255, 190, param_id, -1,
                                                             mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE))

    def recv_match(self, type, blocking=False, timeout=None):
        types = [type] if isinstance(type, str) else type
        while self.inbox:
            msg = self.inbox.popleft()
            if msg.get_type() in types:
                return msg
        if self.clock is not None:
            self.clock.now_s += timeout or 0.0
        else:
            time.sleep(min(timeout or 0.0, 0.01))
        return None


class FakeMonotonic:
    """The clock the client's waits count (a connection's `clock_s`, see gcs_clock.now_s):
    `monotonic()` reads `now_s`, which only the link's waits move, so how long the client waited is
    known exactly and costs no wall time."""

    def __init__(self):
        self.now_s = 0.0

    def monotonic(self) -> float:
        return self.now_s


TABLE = {f"P_{index:02d}": float32(index / 10) for index in range(30)}


def test_fetch_all_recovers_lost_list_entries_by_index():
    # GIVEN a link that loses three list entries, and one of the re-requests too
    link = ScriptedLink(TABLE)
    link.lose_in_list = {3, 17, 29}
    link.lose_reads_once = {17}
    # WHEN the GCS fetches the list
    fetched = param_client.fetch_all(link, timeout_s=10)
    # THEN it has every parameter in index order, got by one list and reads by index of the gaps only
    assert list(fetched) == list(TABLE)
    assert {name: p.value for name, p in fetched.items()} == TABLE
    assert [p.index for p in fetched.values()] == list(range(30))
    assert link.requests.count(("list",)) == 1
    assert sorted(r[2] for r in link.requests if r[0] == "read") == [3, 17, 17, 29]


def test_fetch_all_takes_values_from_the_targeted_autopilot_only():
    link = ScriptedLink(TABLE)
    link.deliver(mavlink.MAVLink_param_value_message(b"P_00", 99.0, REAL32, 30, 0), system=2)
    link.deliver(mavlink.MAVLink_param_value_message(b"P_01", 99.0, REAL32, 2, 0), component=154)
    assert {name: p.value for name, p in param_client.fetch_all(link, timeout_s=10).items()} == TABLE


def test_fetch_all_gives_up_on_a_silent_vehicle_after_three_lists():
    # GIVEN a vehicle that never answers, and the client's clock moved only by its waits on the link
    clock = FakeMonotonic()
    link = ScriptedLink(TABLE)
    link.silent, link.clock, link.clock_s = True, clock, clock.monotonic
    sent_at = []
    send = link.param_request_list_send
    link.param_request_list_send = lambda *ids: (sent_at.append(clock.now_s), send(*ids))
    # WHEN the GCS fetches the list THEN it gives up, saying why, after three lists
    with pytest.raises(GcsError, match="no PARAM_VALUE from vehicle 1 after 3 PARAM_REQUEST_LIST"):
        param_client.fetch_all(link, timeout_s=10)
    assert link.requests == [("list",)] * 3
    # AND each list was sent again once the link had been quiet for LIST_QUIET_S (to within one
    #     poll), and it gave up one quiet period after the third: 1.5 s, not the 10 s timeout
    gave_up_at = clock.now_s
    waits = [b - a for a, b in zip(sent_at, [*sent_at[1:], gave_up_at])]
    assert sent_at[0] == 0.0 and len(waits) == 3
    assert all(param_client.LIST_QUIET_S <= wait <= param_client.LIST_QUIET_S + param_client._POLL_S + 1e-9
               for wait in waits), waits


def test_fetch_all_refuses_a_table_whose_count_changes():
    link = ScriptedLink(TABLE)
    link.deliver(link.value_message(0, count=31))
    with pytest.raises(GcsError, match="changed param_count from 31 to 30"):
        param_client.fetch_all(link, timeout_s=10)


def test_fetch_all_names_the_indices_it_never_got():
    link = ScriptedLink(TABLE)
    link.lose_in_list = {5}
    link.param_request_read_send = lambda *args: None  # the vehicle stops answering reads
    with pytest.raises(GcsError, match=r"did not send parameter indices \[5\]"):
        param_client.fetch_all(link, timeout_s=10)


def test_set_takes_the_matching_echo_after_a_stale_one():
    # GIVEN a late answer to an earlier read (the old value) still on its way
    link = ScriptedLink(TABLE)
    link.deliver(link.value_message(4))
    # WHEN the GCS sets a new value THEN the stale echo is not taken for a refusal
    assert param_client.set(link, "P_04", 7.5) == 7.5
    assert link.table["P_04"] == 7.5


def test_set_refusal_with_param_error_and_without():
    link = ScriptedLink(TABLE, max_value=10.0)
    with pytest.raises(ParamRefused, match="MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE") as refused:
        param_client.set(link, "P_04", 50.0)
    assert (refused.value.name, refused.value.requested, refused.value.held) == ("P_04", 50.0, TABLE["P_04"])
    old_vehicle = ScriptedLink(TABLE, max_value=10.0, param_error=False)
    with pytest.raises(ParamRefused, match="echoed another value") as refused:
        param_client.set(old_vehicle, "P_04", 50.0, timeout_s=0.6)
    assert refused.value.held == TABLE["P_04"]
    assert [r[0] for r in old_vehicle.requests] == ["read", "set"]  # the type read first; answered: not retried


def test_unknown_names_are_errors_after_bounded_retries():
    link = ScriptedLink(TABLE)
    with pytest.raises(GcsError, match="no PARAM_VALUE for NOPE from vehicle 1 after 3 requests") as unknown:
        param_client.get(link, "NOPE", timeout_s=0.6)
    assert not isinstance(unknown.value, ParamRefused)
    assert link.requests == [("read", "NOPE", -1)] * 3
    with pytest.raises(GcsError, match="no PARAM_VALUE for NOPE"):  # reading its type
        param_client.set(link, "NOPE", 1.0, timeout_s=0.6)
    with pytest.raises(GcsError, match="no PARAM_VALUE echo for NOPE"):
        param_client.set(link, "NOPE", 1.0, timeout_s=0.6, param_type=REAL32)
    with pytest.raises(ValueError, match="not a parameter name"):
        param_client.get(link, "SEVENTEEN_CHARS_X")
    with pytest.raises(ValueError, match="float32 range"):
        param_client.set(link, "P_01", 1e39)


# --- integer parameters ------------------------------------------------------------------------------

INT_TABLE = {"MODE": 2, "OFFSET": -1, "BIG": 2**24 + 1, "GAIN": float32(0.35)}
INT_TYPES = {"MODE": INT32, "OFFSET": INT32, "BIG": INT32}


def test_px4_integers_are_read_from_their_bytes():
    # GIVEN a PX4 vehicle, whose INT32 PARAM_VALUEs carry the integer's bytes (-1 is a NaN float)
    link = ScriptedLink(INT_TABLE, types=INT_TYPES, autopilot=PX4)
    # WHEN the GCS fetches and reads them THEN it gets the integers, typed, and floats as floats
    fetched = param_client.fetch_all(link, timeout_s=10)
    assert {name: p.value for name, p in fetched.items()} == INT_TABLE
    assert all(type(fetched[name].value) is int for name in INT_TYPES)
    assert (fetched["MODE"].type, fetched["GAIN"].type) == (INT32, REAL32)
    assert param_client.get(link, "OFFSET").value == -1


def test_px4_integer_set_sends_the_bytes_with_the_vehicles_type_read_first():
    link = ScriptedLink(INT_TABLE, max_value=2**31, types=INT_TYPES, autopilot=PX4)
    # WHEN the GCS sets an integer without knowing its type THEN it reads the type, then sends
    # INT32 with the bytes (PX4 would not answer a REAL32), and returns the held integer
    assert param_client.set(link, "OFFSET", -7) == -7
    assert [r[0] for r in link.requests] == ["read", "set"]
    (_, _, wire, param_type) = link.requests[-1]
    assert param_type == INT32 and int32_of(wire) == -7 and link.table["OFFSET"] == -7
    # AND with the type known, a whole float is sent as the integer, no read first
    assert param_client.set(link, "BIG", 16777219.0, param_type=INT32) == 16777219
    assert link.requests[-1][0] == "set" and link.table["BIG"] == 16777219


@pytest.mark.parametrize("value, message", [(2.5, "not a whole number"), (2**31, "outside the range")])
def test_a_value_the_integer_type_cannot_hold_is_refused_before_sending(value, message):
    link = ScriptedLink(INT_TABLE, types=INT_TYPES, autopilot=PX4)
    with pytest.raises(ValueError, match=message):
        param_client.set(link, "MODE", value, param_type=INT32)
    assert link.requests == []


def test_a_set_of_the_wrong_type_gets_no_echo_from_px4():
    # GIVEN a caller that names REAL32 for PX4's INT32 parameter (the client's clock moved by its waits)
    clock = FakeMonotonic()
    link = ScriptedLink(INT_TABLE, types=INT_TYPES, autopilot=PX4)
    link.clock, link.clock_s = clock, clock.monotonic
    # THEN PX4 stays silent and the client says so after its retries, value unchanged
    with pytest.raises(GcsError, match="no PARAM_VALUE echo for MODE"):
        param_client.set(link, "MODE", 3, timeout_s=0.6, param_type=REAL32)
    assert link.table["MODE"] == 2


def test_ardupilot_integers_are_cast_both_ways():
    # GIVEN an ArduPilot vehicle (C-cast), with an AP_Int8 among its integers
    link = ScriptedLink(INT_TABLE, types={**INT_TYPES, "MODE": INT8}, autopilot=ARDUPILOT)
    # WHEN the GCS reads and sets them THEN the float is the number, for every integer type
    fetched = param_client.fetch_all(link, timeout_s=10)
    # (a float32 cannot hold 2**24 + 1: C-cast loses it, as ArduPilot's own values would)
    assert {name: p.value for name, p in fetched.items()} == {**INT_TABLE, "BIG": 2**24}
    assert fetched["MODE"].type == INT8
    assert param_client.set(link, "MODE", 3) == 3
    (_, _, wire, param_type) = link.requests[-1]
    assert (wire, param_type) == (3.0, INT8)
    with pytest.raises(ValueError, match="outside the range of MAV_PARAM_TYPE_INT8"):
        param_client.set(link, "MODE", 300, param_type=INT8)


@pytest.mark.parametrize("param_type, value", [(mavlink.MAV_PARAM_TYPE_UINT8, 200), (INT8, -5),
                                               (mavlink.MAV_PARAM_TYPE_UINT16, 65535),
                                               (mavlink.MAV_PARAM_TYPE_INT16, -32768),
                                               (mavlink.MAV_PARAM_TYPE_UINT32, 2**32 - 1), (INT32, -(2**31))])
def test_bytewise_values_of_every_integer_type_round_trip(param_type, value):
    # the integer in the float's first bytes (little-endian, as MAVProxy packs it), the rest zero
    wire = param_client.encode_value(value, param_type, param_client.BYTEWISE)
    assert param_client.decode_value(wire, param_type, param_client.BYTEWISE) == value


def test_the_encoding_follows_the_vehicles_autopilot():
    assert param_client.param_encoding(ScriptedLink({}, autopilot=PX4)) == param_client.BYTEWISE
    assert param_client.param_encoding(ScriptedLink({}, autopilot=ARDUPILOT)) == param_client.C_CAST
    link = ScriptedLink({})
    assert param_client.param_encoding(link, sysid=7) == param_client.BYTEWISE  # not heard: PX4's way
