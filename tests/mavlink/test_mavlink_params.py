"""The parameter server against the MAVLink parameter protocol, with fake GCS peers.

Every message crosses a real pymavlink MAVLink 2 encoder and decoder in both directions, so
param_id padding, float32 rounding and source ids are what a socket would carry. Spec:
mavlink-devguide services/parameter.md.
"""

from __future__ import annotations

import math
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.mavlink.fake_gcs import FakeGcs
from firmware_sim.mavlink import params as mavlink_params
from firmware_sim.mavlink.params import (BROADCAST, BYTEWISE, C_CAST, PARAM_BURST, PARAM_INTERVAL_US, ParamServer,
                                         c_cast_to_int32, int32_as_float_bytes, int32_from_float_bytes, param_name,
                                         value_from_wire)
from firmware_sim.emulator_params import default_store
from slidequad_fc.params import INT32_MAX, INT32_MIN, ParamDef, ParamKind, ParamStore


VEHICLE_SYSID, VEHICLE_COMPID = 1, 1
GCS_SYSID, GCS_COMPID = 255, mavlink.MAV_COMP_ID_MISSIONPLANNER
TICK_US = 10_000  # update at 100 Hz here (the vehicle calls it on every receive tick, 250 Hz)
REAL32, INT32 = mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_INT32
NAN, INF = float("nan"), float("inf")
LONG_NAME = "SIXTEEN_CHARS_XY"  # exactly 16: sent without a NUL

SMALL_TABLE = (
    ParamDef("GAIN_P", 0.2, 0.0, 1.0, "", "a gain"),
    ParamDef("RATE_MAX", 0.1, 0.0, 0.1, "rad/s", "a bound that is not a float32"),
    ParamDef("ANGLE_LIM", 1.0, -math.pi, math.pi, "rad", "bounds of pi"),
    ParamDef(LONG_NAME, 3.0, 0.0, 10.0, "", "a name of the maximum length"),
    ParamDef("TRIM", 0.123456789, 0.0, 1.0, "", "a default with more digits than float32 holds"),
    ParamDef("MODE", 1, 0, 3, "enum", "an integer choice", kind=ParamKind.INT32),
    ParamDef("OFFSET", 0, INT32_MIN, INT32_MAX, "", "an integer of the whole int32 range", kind=ParamKind.INT32),
)
# int32s whose bytes are unusual floats: -1 and INT32_MAX are NaNs, INT32_MIN is -0.0, 0x7F800000
# infinity, 2**24 + 1 has no float32 (a C-cast cannot carry it, bytewise can)
EDGE_INTS = (-1, INT32_MIN, INT32_MAX, 0x7F800000, -2, 2**24 + 1, 3)
# what pymavlink's float field cannot carry bytewise: the signalling-NaN patterns, quieted on decoding
SNAN_BANDS = ((-8388607, -4194305), (2139095041, 2143289343))


def f32(value: float) -> bytes:
    return struct.pack("<f", value)


class Bench:
    """The server and its store; what it sends is packed as the vehicle and decoded as a GCS would."""

    def __init__(self, store: ParamStore | None = None, **server_options):
        self.now_us = 0
        self.store = store if store is not None else ParamStore(SMALL_TABLE)
        self._vehicle_encoder = mavlink.MAVLink(None, srcSystem=VEHICLE_SYSID, srcComponent=VEHICLE_COMPID)
        self.vehicle_decoder = mavlink.MAVLink(None)
        self._gcs_decoder = mavlink.MAVLink(None)
        self.outbox: list[tuple[object, object]] = []  # (target, decoded message), in send order
        self.changes: list[tuple[str, float]] = []
        self.server = ParamServer(self.store, VEHICLE_SYSID, VEHICLE_COMPID, self._on_send,
                                  on_change=lambda name, value: self.changes.append((name, value)), **server_options)

    def _on_send(self, message, target):
        (decoded,) = self._gcs_decoder.parse_buffer(message.pack(self._vehicle_encoder))
        self.outbox.append((target, decoded))

    def gcs(self, target="gcs-a", system_id=GCS_SYSID, component_id=GCS_COMPID) -> "Gcs":
        return Gcs(self, target, system_id, component_id)

    def current_us(self) -> int:
        return self.now_us

    def tick(self) -> None:
        self.now_us += TICK_US
        self.server.update(self.now_us)


class Gcs(FakeGcs):
    """The fake ground station with the parameter protocol's client side."""

    def request_list(self, target_system=VEHICLE_SYSID, target_component=0) -> None:
        self.send(mavlink.MAVLink_param_request_list_message(target_system, target_component))

    def read(self, name: str = "", index: int = -1, target_component=VEHICLE_COMPID) -> list:
        self.send(mavlink.MAVLink_param_request_read_message(VEHICLE_SYSID, target_component,
                                                             name.encode("ascii"), index))
        return self.take()

    def set(self, name: str, value: float, param_type: int = REAL32) -> list:
        self.send(mavlink.MAVLink_param_set_message(VEHICLE_SYSID, VEHICLE_COMPID, name.encode("ascii"),
                                                    value, param_type))
        return self.take()


def only(messages: list, type_name: str):
    matching = [m for m in messages if m.get_type() == type_name]
    assert len(matching) == 1, messages
    return matching[0]


def assert_value(msg, store: ParamStore, name: str, encoding: int = BYTEWISE) -> None:
    """A PARAM_VALUE that reports `name` exactly as the store holds it, with its declared type (an
    INT32 in `encoding`), table index and count."""
    assert msg.get_type() == "PARAM_VALUE"
    assert msg.param_id == name
    if store.definition(name).kind is ParamKind.INT32:
        assert msg.param_type == INT32
        if encoding == BYTEWISE:
            assert int32_from_float_bytes(msg.param_value) == store.get(name)
        else:
            assert msg.param_value == store.get(name)
    else:
        assert msg.param_type == REAL32
        assert f32(msg.param_value) == f32(store.get(name))
    assert (msg.param_count, msg.param_index) == (len(store), store.index(name))


def run_until_quiet(bench: Bench, ticks: int = 500) -> None:
    for _ in range(ticks):
        bench.tick()


# --- read all ------------------------------------------------------------------------------------

@pytest.mark.parametrize("encoding", [BYTEWISE, C_CAST])
def test_request_list_streams_every_parameter_once_in_table_order_with_its_type(encoding):
    # GIVEN the emulator's full parameter table, on a PX4-like (bytewise) or ArduPilot-like (C-cast) vehicle
    bench = Bench(default_store(), encoding=encoding)
    gcs = bench.gcs()
    # WHEN a GCS requests the list (QGC addresses MAV_COMP_ID_ALL) and the loop runs
    gcs.request_list()
    run_until_quiet(bench)
    # THEN each parameter came exactly once, indices 0..count-1 in table order, count constant
    values = gcs.take("PARAM_VALUE")
    names = [definition.name for definition in bench.store]
    assert [v.param_index for v in values] == list(range(len(names)))
    assert {v.param_count for v in values} == {len(names)}
    for msg in values:
        assert_value(msg, bench.store, names[msg.param_index], encoding)
    # AND the integers are the ones PX4 declares INT32 (and our own enums and switches)
    integers = {v.param_id for v in values if v.param_type == INT32}
    assert {"NAV_DLL_ACT", "COM_LOW_BAT_ACT", "GF_ACTION", "SQ_CTRL_MODE", "SIM_GPS_FAIL"} <= integers
    assert {"COM_DISARM_LAND", "MPC_XY_P", "BAT_LOW_THR"}.isdisjoint(integers)
    assert len(integers) == sum(d.kind is ParamKind.INT32 for d in bench.store)


def test_list_is_sent_to_the_requester_only():
    # GIVEN two peers
    bench = Bench()
    asking, other = bench.gcs("gcs-a"), bench.gcs("gcs-b", system_id=254)
    # WHEN one requests the list
    asking.request_list()
    run_until_quiet(bench)
    # THEN only it receives the entries
    assert len(asking.take("PARAM_VALUE")) == len(bench.store)
    assert other.take() == []


def test_list_is_paced_by_time_not_dumped_at_once():
    # GIVEN a table of 250 parameters and an update loop at 100 Hz
    table = [ParamDef(f"P{i:03d}", 0.0, 0.0, 1.0, "", "") for i in range(250)]
    bench = Bench(ParamStore(table))
    gcs = bench.gcs()
    # WHEN the list is requested
    gcs.request_list()
    assert gcs.take() == []  # nothing leaves before the loop runs
    per_tick = []
    for _ in range(100):  # one second
        bench.tick()
        per_tick.append(len(gcs.take("PARAM_VALUE")))
    # THEN one goes out per PARAM_INTERVAL_US, so all 250 arrive within the second, never in one burst
    expected_per_tick = TICK_US // PARAM_INTERVAL_US
    assert sum(per_tick) == 250
    assert max(per_tick) <= expected_per_tick + 1  # + 1: the first entry is due at the request
    assert sum(per_tick[:10]) <= 10 * expected_per_tick + 1  # 100 ms: no more than the rate allows


def test_a_stalled_loop_resumes_with_at_most_one_burst():
    # GIVEN a list in progress
    bench = Bench(ParamStore([ParamDef(f"P{i:03d}", 0.0, 0.0, 1.0, "", "") for i in range(100)]))
    gcs = bench.gcs()
    gcs.request_list()
    bench.tick()
    sent_before = len(gcs.take("PARAM_VALUE"))
    # WHEN the loop stalls for a second, then runs again
    bench.now_us += 1_000_000
    bench.tick()
    # THEN the backlog is not dumped: one burst, then the normal pace
    assert len(gcs.take("PARAM_VALUE")) == PARAM_BURST
    run_until_quiet(bench)
    assert sent_before + PARAM_BURST + len(gcs.take("PARAM_VALUE")) == 100


def test_a_second_request_list_restarts_from_index_zero():
    # GIVEN a list half sent
    bench = Bench(default_store())
    gcs = bench.gcs()
    gcs.request_list()
    bench.tick()
    first = gcs.take("PARAM_VALUE")
    assert 0 < len(first) < len(bench.store)
    # WHEN the GCS asks again
    gcs.request_list()
    run_until_quiet(bench)
    # THEN the list starts over and completes: every index, in order, once
    assert [v.param_index for v in gcs.take("PARAM_VALUE")] == list(range(len(bench.store)))


def test_two_peers_listing_at_once_each_get_a_complete_list():
    # GIVEN QGC and MAVProxy connecting together, the second a little later
    bench = Bench(default_store())
    qgc, mavproxy = bench.gcs("qgc"), bench.gcs("mavproxy", system_id=254, component_id=190)
    qgc.request_list()
    bench.tick()
    mavproxy.request_list()
    # WHEN the loop runs
    run_until_quiet(bench)
    # THEN each peer received every index once; the second request did not cut the first short
    for peer in (qgc, mavproxy):
        assert sorted(v.param_index for v in peer.take("PARAM_VALUE")) == list(range(len(bench.store)))


# --- read one ------------------------------------------------------------------------------------

def test_read_by_name_answers_the_requester_with_that_parameter():
    bench = Bench()
    gcs = bench.gcs()
    # WHEN a parameter is read by name (param_index -1)
    answer = gcs.read("RATE_MAX")
    # THEN exactly one PARAM_VALUE reports it
    assert len(answer) == 1
    assert_value(answer[0], bench.store, "RATE_MAX")


@pytest.mark.parametrize("index, name", [(0, "GAIN_P"), (2, "ANGLE_LIM")])
def test_read_by_index_ignores_the_name(index, name):
    bench = Bench()
    gcs = bench.gcs()
    answer = gcs.read("RATE_MAX", index=index)
    assert len(answer) == 1
    assert_value(answer[0], bench.store, name)


def test_a_sixteen_character_name_travels_without_nul_both_ways():
    bench = Bench()
    gcs = bench.gcs()
    # WHEN the 16-char parameter is read by name and set by name
    assert_value(only(gcs.read(LONG_NAME), "PARAM_VALUE"), bench.store, LONG_NAME)
    echo = only(gcs.set(LONG_NAME, 4.0), "PARAM_VALUE")
    # THEN both work and the echo names it in full
    assert echo.param_id == LONG_NAME and bench.store.get(LONG_NAME) == 4.0


@pytest.mark.parametrize("name, index", [("NO_SUCH_PARAM", -1), ("", len(SMALL_TABLE)), ("", 32767)])
def test_read_of_a_missing_parameter_is_answered_with_param_error_and_statustext(name, index):
    bench = Bench()
    gcs = bench.gcs()
    # WHEN an unknown name or an index beyond the table is read
    answer = gcs.read(name, index)
    # THEN no PARAM_VALUE, but PARAM_ERROR(DOES_NOT_EXIST) to the requester, naming it as asked, and a reason
    assert not [m for m in answer if m.get_type() == "PARAM_VALUE"]
    error = only(answer, "PARAM_ERROR")
    assert (error.target_system, error.target_component) == (GCS_SYSID, GCS_COMPID)
    assert (error.param_id, error.param_index, error.error) == (name, index, mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST)
    assert only(answer, "STATUSTEXT").text


def test_without_param_error_in_the_dialect_a_statustext_still_explains(monkeypatch):
    # GIVEN a pymavlink whose dialect predates PARAM_ERROR
    monkeypatch.setattr(mavlink_params, "HAS_PARAM_ERROR", False)
    bench = Bench()
    # WHEN an unknown parameter is read
    answer = bench.gcs().read("NO_SUCH_PARAM")
    # THEN the only answer is the STATUSTEXT
    assert [m.get_type() for m in answer] == ["STATUSTEXT"]
    assert "NO_SUCH_PARAM" in answer[0].text


# --- write ---------------------------------------------------------------------------------------

def test_accepted_set_changes_the_store_broadcasts_the_echo_and_calls_on_change():
    # GIVEN two GCSs
    bench = Bench()
    setter, watcher = bench.gcs("gcs-a"), bench.gcs("gcs-b", system_id=254)
    # WHEN one sets a parameter
    setter.set("GAIN_P", 0.35)
    # THEN the value is stored (as the decimal typed, not float32's 0.3499999940)
    assert bench.store.get("GAIN_P") == 0.35
    # AND a PARAM_VALUE with the new value is broadcast, so both GCSs see it
    echoes = [msg for target, msg in bench.outbox if target is BROADCAST]
    assert len(echoes) == 1
    assert_value(echoes[0], bench.store, "GAIN_P")
    assert len(watcher.take("PARAM_VALUE")) == 1
    # AND the runtime is told once
    assert bench.changes == [("GAIN_P", 0.35)]


def test_repeated_set_is_echoed_again_without_a_second_change():
    # GIVEN a set whose echo the GCS lost
    bench = Bench()
    gcs = bench.gcs()
    gcs.set("GAIN_P", 0.5)
    generation = bench.store.generation
    # WHEN the GCS retries the same set
    answer = gcs.set("GAIN_P", 0.5)
    # THEN it gets the echo again, and nothing changes a second time
    assert_value(only(answer, "PARAM_VALUE"), bench.store, "GAIN_P")
    assert bench.store.generation == generation and bench.changes == [("GAIN_P", 0.5)]


@pytest.mark.parametrize("name", ["TRIM", "RATE_MAX"])
def test_writing_back_what_was_read_is_not_a_change(name):
    # GIVEN defaults float32 cannot hold (0.123456789 has more digits; 0.1 is also the maximum)
    bench = Bench()
    gcs = bench.gcs()
    default = bench.store.get(name)
    read = only(gcs.read(name), "PARAM_VALUE")
    # WHEN the GCS writes back the float32 it read (QGC saving an untouched page)
    gcs.set(name, read.param_value)
    # THEN the stored value is still exactly the default and no change is reported
    assert bench.store.get(name) == default and bench.changes == []


@pytest.mark.parametrize("bound", [math.pi, -math.pi])
def test_the_float32_of_a_bound_sets_the_bound(bound):
    # GIVEN a bound whose float32 lies outside it (float32(pi) > pi)
    bench = Bench()
    assert abs(struct.unpack("<f", f32(bound))[0]) > math.pi
    # WHEN a GCS sets the bound it read from metadata
    answer = bench.gcs().set("ANGLE_LIM", bound)
    # THEN it is accepted as exactly the bound
    assert bench.store.get("ANGLE_LIM") == bound
    assert_value(only(answer, "PARAM_VALUE"), bench.store, "ANGLE_LIM")


@pytest.mark.parametrize("value", [1.5, -0.01, NAN, INF, -INF])
def test_refused_set_echoes_the_old_value_and_explains(value):
    # GIVEN a parameter at its default and two GCSs
    bench = Bench()
    setter, watcher = bench.gcs("gcs-a"), bench.gcs("gcs-b", system_id=254)
    generation = bench.store.generation
    # WHEN a value out of range or not finite is set
    answer = setter.set("GAIN_P", value)
    # THEN the store is unchanged and nobody is told of a change
    assert bench.store.get("GAIN_P") == 0.2 and bench.store.generation == generation and bench.changes == []
    # AND the echo, broadcast, carries the old value (devguide: even if the write fails)
    assert_value(only(answer, "PARAM_VALUE"), bench.store, "GAIN_P")
    assert len(watcher.take("PARAM_VALUE")) == 1
    # AND the setter alone gets PARAM_ERROR(VALUE_OUT_OF_RANGE) and the reason
    error = only(answer, "PARAM_ERROR")
    assert (error.target_system, error.target_component) == (GCS_SYSID, GCS_COMPID)
    assert (error.param_id, error.param_index, error.error) == ("GAIN_P", -1,
                                                                mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
    assert "GAIN_P" in only(answer, "STATUSTEXT").text
    assert watcher.take("PARAM_ERROR") == [] and watcher.take("STATUSTEXT") == []


def test_set_of_an_unknown_name_changes_nothing_and_says_it_does_not_exist():
    bench = Bench()
    before = bench.store.values()
    answer = bench.gcs().set("NO_SUCH_PARAM", 1.0)
    assert bench.store.values() == before and bench.changes == []
    assert not [m for m in answer if m.get_type() == "PARAM_VALUE"]  # no value exists to report
    assert only(answer, "PARAM_ERROR").error == mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST


# --- announcing changes ---------------------------------------------------------------------------

PX4_DELAY_US = 5_000  # PX4's MavlinkParametersManager: changed parameters go out 5 ms after the update


def px4_bench(store: ParamStore | None = None) -> Bench:
    """PX4's parameter manager: the echo on the requester's link, every change announced after 5 ms."""
    return Bench(store, echo_broadcast=False, announce_delay_us=PX4_DELAY_US)


def test_px4_answers_a_set_on_the_requesters_link_then_announces_it_to_every_peer_after_5_ms():
    # GIVEN a PX4-like vehicle and two GCSs that have looked at the store
    bench = px4_bench()
    setter, watcher = bench.gcs("gcs-a"), bench.gcs("gcs-b", system_id=254)
    bench.server.update(bench.now_us)
    # WHEN one sets an integer parameter (MAVSDK's set_param_int: the int32's bytes, typed INT32)
    echo = only(setter.set("MODE", int32_as_float_bytes(2), INT32), "PARAM_VALUE")
    # THEN the setter alone has the echo at once (PX4's send_param on the requesting channel)
    assert_value(echo, bench.store, "MODE")
    assert watcher.take() == []
    # AND nobody hears more until 5 ms have passed since the change was noticed
    bench.server.update(bench.now_us)
    bench.server.update(bench.now_us + PX4_DELAY_US - 1)
    assert setter.take() == [] and watcher.take() == []
    # AND then one PARAM_VALUE goes to every peer with the new value, its index and the count: the
    # setter hears it a second time, after its own request was answered (what MAVSDK's parameter
    # subscriptions, the Failure plugin's SYS_FAILURE_EN, are fed with), the watcher once
    bench.server.update(bench.now_us + PX4_DELAY_US)
    (announced,) = [msg for target, msg in bench.outbox[-1:] if target is BROADCAST]
    assert_value(announced, bench.store, "MODE")
    assert int32_from_float_bytes(announced.param_value) == 2
    assert len(setter.take("PARAM_VALUE")) == len(watcher.take("PARAM_VALUE")) == 1
    # AND once only
    run_until_quiet(bench, 10)
    assert setter.take() == [] and watcher.take() == []


def test_px4_refused_or_repeated_sets_are_answered_to_the_requester_and_announce_nothing():
    bench = px4_bench()
    setter, watcher = bench.gcs("gcs-a"), bench.gcs("gcs-b", system_id=254)
    setter.set("GAIN_P", 0.5)
    run_until_quiet(bench, 10)
    setter.take(), watcher.take()
    # WHEN the same value is set again, and then a value out of range
    assert_value(only(setter.set("GAIN_P", 0.5), "PARAM_VALUE"), bench.store, "GAIN_P")
    assert_value(only(setter.set("GAIN_P", 1.5), "PARAM_VALUE"), bench.store, "GAIN_P")  # the unchanged value
    run_until_quiet(bench, 10)
    # THEN nothing changed, so nothing is announced, and the watcher heard none of it
    assert setter.take("PARAM_VALUE") == [] and watcher.take() == []


START_TIME_TABLE = SMALL_TABLE + (ParamDef("FRAME_KF", 2.0, 1.0, 3.0, "", "read at start only", reboot_required=True),)


@pytest.mark.parametrize("px4", [True, False], ids=["px4", "ardupilot"])
def test_a_start_time_parameter_set_is_stored_echoed_announced_and_the_setter_told_it_applies_at_the_next_start(px4):
    # GIVEN either profile's parameter manager and two GCSs
    store = ParamStore(START_TIME_TABLE)
    bench = px4_bench(store) if px4 else Bench(store)
    setter, watcher = bench.gcs("gcs-a"), bench.gcs("gcs-b", system_id=254)
    bench.server.update(bench.now_us)
    # WHEN one sets a parameter read only at start
    answer = setter.set("FRAME_KF", 2.5)
    # THEN it is stored and echoed as any other, and then the setter alone is told, at INFO, once
    assert store.get("FRAME_KF") == 2.5 and bench.changes == [("FRAME_KF", 2.5)]
    echo, text = answer
    assert_value(echo, store, "FRAME_KF")
    assert (text.get_type(), text.severity, text.text) == ("STATUSTEXT", mavlink.MAV_SEVERITY_INFO,
                                                            "FRAME_KF: applies at the next start")
    # AND the announcement goes out as for a live one (PX4: to every peer 5 ms later; ArduPilot's
    # broadcast echo is its announcement), with no second text
    run_until_quiet(bench, 10)
    assert setter.take("STATUSTEXT") == [] and watcher.take("STATUSTEXT") == []
    # AND setting the value it holds again (a GCS's retry) is echoed without a text
    assert [m.get_type() for m in setter.set("FRAME_KF", 2.5)] == ["PARAM_VALUE"]


def test_a_live_parameter_set_gets_no_text():
    bench = px4_bench(ParamStore(START_TIME_TABLE))
    assert [m.get_type() for m in bench.gcs().set("GAIN_P", 0.5)] == ["PARAM_VALUE"]


def test_a_change_made_outside_the_protocol_is_announced_to_every_peer_in_table_order():
    # GIVEN a PX4-like vehicle on the emulator's table
    bench = px4_bench(default_store())
    gcs = bench.gcs()
    bench.server.update(bench.now_us)
    # WHEN the flight code writes parameters itself (its baro calibration), one of them twice and
    # one changed and changed back before the server looks
    for name, value in (("CAL_BARO0_OFF", 12.5), ("MPC_XY_P", 1.5), ("CAL_BARO0_OFF", 13.0),
                        ("NAV_DLL_ACT", 2), ("NAV_DLL_ACT", bench.store.get("NAV_DLL_ACT"))):
        bench.store.set(name, value)
    run_until_quiet(bench, 10)
    # THEN each changed one is announced once, broadcast, in table order, with the value it holds
    announced = gcs.take("PARAM_VALUE")
    names = sorted(("CAL_BARO0_OFF", "MPC_XY_P"), key=bench.store.index)
    assert [msg.param_id for msg in announced] == names
    assert all(target is BROADCAST for target, msg in bench.outbox)
    for msg in announced:
        assert_value(msg, bench.store, msg.param_id)
    assert bench.store.get("CAL_BARO0_OFF") == 13.0


def test_many_changes_are_announced_at_most_a_burst_per_update():
    bench = px4_bench(default_store())
    bench.server.update(0)
    names = [definition.name for definition in bench.store if definition.kind is ParamKind.FLOAT][:PARAM_BURST + 3]
    for name in names:
        definition = bench.store.definition(name)
        bench.store.set(name, definition.max_value if bench.store.get(name) != definition.max_value
                        else definition.min_value)
    bench.server.update(0)
    bench.server.update(PX4_DELAY_US)
    assert len(bench.outbox) == PARAM_BURST
    bench.server.update(PX4_DELAY_US)
    assert [msg.param_id for _, msg in bench.outbox] == names


def test_ardupilot_broadcasts_the_echo_once_and_announces_other_changes_at_the_next_update():
    # GIVEN the devguide's (and ArduPilot's) vehicle: a broadcast echo, changes announced at once
    bench = Bench()
    setter, watcher = bench.gcs("gcs-a"), bench.gcs("gcs-b", system_id=254)
    # WHEN a GCS sets a parameter THEN both hear the echo, and no second copy follows
    echoes = [m for m in setter.set("GAIN_P", 0.35) if m.get_type() == "PARAM_VALUE"]
    run_until_quiet(bench, 10)
    assert len(echoes + setter.take("PARAM_VALUE")) == len(watcher.take("PARAM_VALUE")) == 1
    # WHEN the vehicle changes one itself THEN both hear it at the next update (AP_Param's notify)
    bench.store.set("TRIM", 0.5)
    bench.tick()
    assert [m.param_id for m in watcher.take("PARAM_VALUE")] == ["TRIM"]
    setter.take()
    # WHEN it stores a calibration of its own, kept quiet as ArduPilot keeps GND_ABS_PRESS
    bench.store.set("GAIN_P", 0.4)
    bench.server.note_quiet_change("GAIN_P")
    run_until_quiet(bench, 10)
    # THEN nobody hears of it, and a request still reads the new value
    assert setter.take() == [] and watcher.take() == []
    assert bench.store.get("GAIN_P") == pytest.approx(0.4)


# --- types ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("value", EDGE_INTS)
def test_bytewise_int32_round_trips_exactly_in_the_float_field(value):
    # GIVEN a PX4-like vehicle (PARAM_ENCODE_BYTEWISE)
    bench = Bench(encoding=BYTEWISE)
    gcs = bench.gcs()
    # WHEN a GCS sets the integer parameter with the int32's bytes in param_value, typed INT32
    answer = gcs.set("OFFSET", int32_as_float_bytes(value), INT32)
    # THEN the store holds exactly that integer, and the echo carries it the same way
    assert bench.store.get("OFFSET") == value
    echo = only(answer, "PARAM_VALUE")
    assert echo.param_type == INT32 and int32_from_float_bytes(echo.param_value) == value
    # AND a read by name reports it again
    assert int32_from_float_bytes(only(gcs.read("OFFSET"), "PARAM_VALUE").param_value) == value


def test_bytewise_int32_out_of_range_is_refused_with_the_old_value_echoed():
    bench = Bench(encoding=BYTEWISE)
    gcs = bench.gcs()
    answer = gcs.set("MODE", int32_as_float_bytes(-1), INT32)
    assert bench.store.get("MODE") == 1 and bench.changes == []
    assert int32_from_float_bytes(only(answer, "PARAM_VALUE").param_value) == 1
    assert only(answer, "PARAM_ERROR").error == mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
    assert "MODE" in only(answer, "STATUSTEXT").text


@pytest.mark.parametrize("name, wire, param_type", [
    ("MODE", 2.0, REAL32),                             # MAVSDK's set_param_float on an integer
    ("MODE", int32_as_float_bytes(2), mavlink.MAV_PARAM_TYPE_INT16),
    ("GAIN_P", int32_as_float_bytes(0), INT32),        # set_param_int on a float
    ("GAIN_P", 0.5, 200),                              # no MAV_PARAM_TYPE at all
])
def test_bytewise_set_of_another_type_changes_nothing_and_gets_no_param_value(name, wire, param_type):
    # GIVEN a PX4-like vehicle and two GCSs
    bench = Bench(encoding=BYTEWISE)
    setter, watcher = bench.gcs("gcs-a"), bench.gcs("gcs-b", system_id=254)
    before, generation = bench.store.values(), bench.store.generation
    # WHEN a PARAM_SET's param_type is not the parameter's
    answer = setter.set(name, wire, param_type)
    # THEN nothing changes and, as PX4, no PARAM_VALUE (nor PARAM_ERROR: the dialect has no type mismatch)
    assert bench.store.values() == before and bench.store.generation == generation and bench.changes == []
    assert [m.get_type() for m in answer] == ["STATUSTEXT"]
    declared = "INT32" if name == "MODE" else "REAL32"
    assert answer[0].text.startswith(f"{name}: PARAM_SET type ") and answer[0].text.endswith(f", not {declared}")
    assert watcher.take() == []


@pytest.mark.parametrize("param_type", [REAL32, INT32, mavlink.MAV_PARAM_TYPE_INT8])
@pytest.mark.parametrize("wire, held", [(2.0, 2), (2.999, 3), (2.5, 2), (0.995, 1), (0.98, 0)])
def test_c_cast_reads_any_type_as_a_number_and_truncates_as_ardupilot(param_type, wire, held):
    # GIVEN an ArduPilot-like vehicle (PARAM_ENCODE_C_CAST): AP_Param::set_float adds 0.01 and truncates
    bench = Bench(encoding=C_CAST)
    # WHEN a GCS sets the integer parameter, whatever type it names
    answer = bench.gcs().set("MODE", wire, param_type)
    # THEN the store holds ArduPilot's integer, echoed as INT32 cast to float
    assert bench.store.get("MODE") == held
    echo = only(answer, "PARAM_VALUE")
    assert (echo.param_type, echo.param_value) == (INT32, held)


@pytest.mark.parametrize("wire", [-1.5, 3.995, NAN, INF])
def test_c_cast_out_of_range_or_not_finite_is_refused_with_the_old_value_echoed(wire):
    bench = Bench(encoding=C_CAST)
    answer = bench.gcs().set("MODE", wire, INT32)
    assert bench.store.get("MODE") == 1 and bench.changes == []
    echo = only(answer, "PARAM_VALUE")
    assert (echo.param_type, echo.param_value) == (INT32, 1.0)
    assert only(answer, "PARAM_ERROR").error == mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE


def test_c_cast_floats_are_read_as_the_number_whatever_the_type_named():
    # GIVEN an ArduPilot-like vehicle: MAVProxy without a type sends REAL32, a script may name INT32
    bench = Bench(encoding=C_CAST)
    gcs = bench.gcs()
    gcs.set("GAIN_P", 0.35, INT32)
    assert bench.store.get("GAIN_P") == 0.35
    assert_value(only(gcs.read("GAIN_P"), "PARAM_VALUE"), bench.store, "GAIN_P", C_CAST)


@pytest.mark.parametrize("wire, whole", [(-1.5, -1.0), (-2.995, -3.0), (1e12, float(INT32_MAX)),
                                         (-1e12, float(INT32_MIN)), (0.0, 0.0)])
def test_c_cast_to_int32_nudges_away_from_zero_truncates_and_clamps(wire, whole):
    assert c_cast_to_int32(wire) == whole


def test_every_integer_parameter_of_the_emulator_fits_the_bytewise_float_field():
    # GIVEN the integers pymavlink cannot carry bytewise (their floats are signalling NaNs, quieted)
    for low, high in SNAN_BANDS:
        assert int32_from_float_bytes(int32_as_float_bytes(low)) != low
        assert int32_from_float_bytes(int32_as_float_bytes(high)) != high
        assert int32_from_float_bytes(int32_as_float_bytes(low - 1)) == low - 1
        assert int32_from_float_bytes(int32_as_float_bytes(high + 1)) == high + 1
    # THEN no integer parameter's range reaches them
    for definition in default_store():
        if definition.kind is ParamKind.INT32:
            assert all(definition.max_value < low or definition.min_value > high for low, high in SNAN_BANDS), \
                definition.name


def test_an_encoding_that_is_not_a_parameter_encoding_is_refused():
    with pytest.raises(ValueError, match="neither"):
        Bench(encoding=mavlink.MAV_PROTOCOL_CAPABILITY_FTP)


# --- addressing ----------------------------------------------------------------------------------

@pytest.mark.parametrize("target_system, target_component, answered", [
    (VEHICLE_SYSID, VEHICLE_COMPID, True),
    (VEHICLE_SYSID, 0, True),   # MAV_COMP_ID_ALL
    (0, 0, True),               # broadcast
    (2, 0, False),              # another vehicle
    (VEHICLE_SYSID, 100, False),  # another component of ours (a camera)
])
def test_requests_are_answered_only_when_addressed_to_us(target_system, target_component, answered):
    bench = Bench()
    gcs = bench.gcs()
    # WHEN each request kind is sent with these targets
    gcs.request_list(target_system, target_component)
    run_until_quiet(bench, ticks=10)
    gcs.send(mavlink.MAVLink_param_request_read_message(target_system, target_component, b"GAIN_P", -1))
    gcs.send(mavlink.MAVLink_param_set_message(target_system, target_component, b"GAIN_P", 0.9, REAL32))
    # THEN all are answered, or none and nothing changes
    values = gcs.take("PARAM_VALUE")
    assert len(values) == (len(bench.store) + 2 if answered else 0)
    assert bench.store.get("GAIN_P") == (0.9 if answered else 0.2)


def test_answers_go_to_the_link_the_request_came_from():
    bench = Bench()
    here, elsewhere = bench.gcs("udp-1"), bench.gcs("udp-2", system_id=254)
    here.read("GAIN_P")
    assert [target for target, _ in bench.outbox] == ["udp-1"]
    assert elsewhere.take() == []


def test_message_types_are_the_three_requests():
    assert ParamServer.MESSAGE_TYPES == {"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"}


# --- helpers -------------------------------------------------------------------------------------

@pytest.mark.parametrize("raw, name", [
    (b"GAIN_P\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00", "GAIN_P"),
    (b"SIXTEEN_CHARS_XY", "SIXTEEN_CHARS_XY"),
    ("GAIN_P\x00junk", "GAIN_P"),
    ("GAIN_P", "GAIN_P"),
])
def test_param_name_strips_nul_padding_from_bytes_or_str(raw, name):
    assert param_name(raw) == name


@pytest.mark.parametrize("typed", [0.35, 0.1, 123.456, 1e-5, 0.0])
def test_value_from_wire_recovers_the_decimal_a_user_typed(typed):
    store = ParamStore([ParamDef("X", 1.0, -1000.0, 1000.0, "", "")])
    on_wire = struct.unpack("<f", f32(typed))[0]
    assert value_from_wire(on_wire, store, "X") == typed
