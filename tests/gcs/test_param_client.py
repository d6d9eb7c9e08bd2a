"""param_client's retries and filtering, against a scripted vehicle on a lossy in-memory link.

The end-to-end behaviour against the real vehicle is in tests/e2e/test_param_client_vehicle.py; here the
link loses, reorders and mixes in messages the way a radio and a shared UDP port do.
"""

from __future__ import annotations

import struct
import time
from collections import deque

import pytest

from gcs_scripts import param_client
from gcs_scripts.mission_client import GcsError, mavlink
from gcs_scripts.param_client import ParamRefused

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


def float32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


class ScriptedLink:
    """Stands in for a pymavlink master (`.mav.*_send`, `recv_match`) with vehicle 1's autopilot
    behind it: answers from `table`, refuses values above `max_value`, loses what it is told to."""

    def __init__(self, table: dict[str, float], max_value: float = 100.0, param_error: bool = True):
        self.target_system, self.target_component = 1, 1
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
        return mavlink.MAVLink_param_value_message(name.encode(), self.table[name], REAL32,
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
        self.requests.append(("set", name, param_value))
        if name not in self.table:
            return
        refused = param_value > self.max_value
        if not refused:
            self.table[name] = float32(param_value)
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
    """Stands in for param_client's `time` module: `monotonic()` reads `now_s`, which only the
    link's waits move, so how long the client waited is known exactly and costs no wall time."""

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


def test_fetch_all_gives_up_on_a_silent_vehicle_after_three_lists(monkeypatch):
    # GIVEN a vehicle that never answers, and the client's clock moved only by its waits on the link
    clock = FakeMonotonic()
    monkeypatch.setattr(param_client, "time", clock)
    link = ScriptedLink(TABLE)
    link.silent, link.clock = True, clock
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
    assert [r[0] for r in old_vehicle.requests] == ["set"]  # answered: not retried


def test_unknown_names_are_errors_after_bounded_retries():
    link = ScriptedLink(TABLE)
    with pytest.raises(GcsError, match="no PARAM_VALUE for NOPE from vehicle 1 after 3 requests") as unknown:
        param_client.get(link, "NOPE", timeout_s=0.6)
    assert not isinstance(unknown.value, ParamRefused)
    assert link.requests == [("read", "NOPE", -1)] * 3
    with pytest.raises(GcsError, match="no PARAM_VALUE echo for NOPE"):
        param_client.set(link, "NOPE", 1.0, timeout_s=0.6)
    with pytest.raises(ValueError, match="not a parameter name"):
        param_client.get(link, "SEVENTEEN_CHARS_X")
    with pytest.raises(ValueError, match="float32 range"):
        param_client.set(link, "P_01", 1e39)
