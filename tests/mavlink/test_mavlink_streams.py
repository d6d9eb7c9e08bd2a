"""The per-endpoint stream table: rates on simulated time, the heartbeat also on the wall clock."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.streams import DEFAULT_RATES_HZ, HEARTBEAT_WALL_MAX_US, NEVER_US, StreamTable


HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE
VFR_HUD = mavlink.MAVLINK_MSG_ID_VFR_HUD
TICK_US = 4_000
WALL_US = 5_000_000_000  # where the fake wall clock starts


def run(table: StreamTable, sim_us: range, wall_of=lambda sim_us: WALL_US + sim_us) -> dict[int, list[int]]:
    """Call `due` at each simulated time; when each message went out, in simulated time."""
    sent: dict[int, list[int]] = {}
    for now_us in sim_us:
        for msg_id in table.due(now_us, wall_of(now_us)):
            sent.setdefault(msg_id, []).append(now_us)
    return sent


def test_every_stream_is_due_at_once_then_at_its_rate_with_its_phase_kept():
    table = StreamTable({HEARTBEAT: 1.0, ATTITUDE: 15.0, VFR_HUD: 4.0})
    sent = run(table, range(0, 3_000_000, TICK_US))
    assert sent[HEARTBEAT] == [0, 1_000_000, 2_000_000]
    assert len(sent[ATTITUDE]) == 45 and len(sent[VFR_HUD]) == 12
    assert sent[VFR_HUD][:3] == [0, 252_000, 500_000]  # 250 ms on a 4 ms tick, phase kept


def test_a_stream_with_rate_zero_is_off_until_asked_and_zero_puts_it_back_off():
    table = StreamTable({ATTITUDE: 15.0, VFR_HUD: 0.0})
    assert table.supports(VFR_HUD) and table.interval_us(VFR_HUD) == -1
    assert VFR_HUD not in run(table, range(0, 1_000_000, TICK_US))
    assert table.set_interval(VFR_HUD, 100_000)
    assert len(run(table, range(1_000_000, 2_000_000, TICK_US))[VFR_HUD]) == 10
    assert table.set_interval(VFR_HUD, 0) and table.interval_us(VFR_HUD) == -1  # its default: off
    assert VFR_HUD not in run(table, range(2_000_000, 3_000_000, TICK_US))


def test_px4s_link_modes_stream_ground_truth_and_scaled_imu_only_on_request_and_highres_imu_onboard():
    hil, scaled, highres = (mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, mavlink.MAVLINK_MSG_ID_SCALED_IMU,
                            mavlink.MAVLINK_MSG_ID_HIGHRES_IMU)
    gcs, api = StreamTable(DEFAULT_RATES_HZ["gcs"]), StreamTable(DEFAULT_RATES_HZ["api"])
    for table in (gcs, api):
        assert table.supports(hil) and table.interval_us(hil) == -1
        assert table.supports(scaled) and table.interval_us(scaled) == -1
    assert gcs.interval_us(highres) == -1 and api.interval_us(highres) == 20_000  # NORMAL: none; ONBOARD: 50 Hz


def test_nothing_is_due_before_next_due_and_something_is_at_it():
    table = StreamTable({HEARTBEAT: 1.0, ATTITUDE: 15.0})
    table.due(0, WALL_US)
    assert table.next_due_us == 66_667
    assert table.due(66_666, WALL_US) == [] and table.due(66_667, WALL_US) == [ATTITUDE]


def test_after_a_stall_each_stream_goes_once_and_restarts_its_phase():
    table = StreamTable({ATTITUDE: 50.0})
    table.due(0, WALL_US)
    assert table.due(1_000_000, WALL_US) == [ATTITUDE]  # 49 missed: one, not a burst
    assert table.next_due_us == 1_020_000


def test_set_interval_zero_restores_minus_one_stops_and_unknown_is_refused():
    table = StreamTable({ATTITUDE: 15.0})
    table.due(0, WALL_US)
    assert table.set_interval(ATTITUDE, 20_000) and table.interval_us(ATTITUDE) == 20_000
    assert table.due(4_000, WALL_US) == [ATTITUDE]  # due at once at the new rate
    assert table.set_interval(ATTITUDE, 100) and table.interval_us(ATTITUDE) == 5_000  # 200 Hz at most
    assert table.set_interval(ATTITUDE, 0) and table.interval_us(ATTITUDE) == 66_667
    assert table.set_interval(ATTITUDE, -1) and table.interval_us(ATTITUDE) == -1
    assert run(table, range(8_000, 1_000_000, TICK_US)) == {} and table.next_due_us == NEVER_US
    assert not table.set_interval(VFR_HUD, 10_000) and table.interval_us(VFR_HUD) == -1
    assert table.set_rate_hz(ATTITUDE, 10.0) and table.interval_us(ATTITUDE) == 100_000


def test_with_simulated_time_frozen_the_heartbeat_goes_once_a_wall_second_and_nothing_else():
    table = StreamTable({HEARTBEAT: 1.0, ATTITUDE: 15.0})
    table.due(0, WALL_US)
    sent = {}
    for wall_us in range(WALL_US + TICK_US, WALL_US + 10_000_000 + TICK_US, TICK_US):
        for msg_id in table.due(0, wall_us):
            sent.setdefault(msg_id, []).append(wall_us)
    assert sent == {HEARTBEAT: [WALL_US + k * 1_000_000 for k in range(1, 11)]}


@pytest.mark.parametrize("speed", [0.1, 0.5, 0.99])
def test_slow_simulated_time_gets_one_heartbeat_per_wall_second_never_two_close_together(speed):
    table = StreamTable({HEARTBEAT: 1.0})
    walls = []
    for tick in range(round(20_000_000 / TICK_US)):  # 20 wall seconds
        wall_us = WALL_US + tick * TICK_US
        if table.due(round(tick * TICK_US * speed), wall_us):
            walls.append(wall_us)
    assert len(walls) == 20
    assert all(gap == HEARTBEAT_WALL_MAX_US for gap in (b - a for a, b in zip(walls, walls[1:])))
    assert table.next_wall_due_us == walls[-1] + HEARTBEAT_WALL_MAX_US


def test_fast_simulated_time_gets_heartbeats_at_their_simulated_interval():
    table = StreamTable({HEARTBEAT: 1.0})
    sent = run(table, range(0, 20_000_000, TICK_US), wall_of=lambda sim_us: WALL_US + sim_us // 20)
    assert sent[HEARTBEAT] == list(range(0, 20_000_000, 1_000_000))


def test_a_heartbeat_that_is_off_stays_off_on_both_clocks():
    table = StreamTable({HEARTBEAT: 1.0})
    table.set_interval(HEARTBEAT, -1)
    assert run(table, range(0, 5_000_000, TICK_US), wall_of=lambda sim_us: WALL_US + 10 * sim_us) == {}
    assert table.next_wall_due_us == NEVER_US


def test_the_heartbeats_own_due_time_follows_its_stream():
    table = StreamTable({HEARTBEAT: 1.0, ATTITUDE: 15.0})
    assert table.heartbeat_due_us <= 0  # due at once
    table.due(0, WALL_US)
    assert table.heartbeat_due_us == 1_000_000 and table.next_due_us == 66_667
    table.due(1_000_000, WALL_US + 1_000_000)
    assert table.heartbeat_due_us == 2_000_000
    table.set_interval(HEARTBEAT, -1)
    assert table.heartbeat_due_us == NEVER_US
    table.set_interval(HEARTBEAT, 500_000)
    assert HEARTBEAT in table.due(1_100_000, WALL_US + 1_100_000) and table.heartbeat_due_us == 1_600_000
    slow = StreamTable({HEARTBEAT: 1.0})
    slow.due(0, WALL_US)
    assert slow.due(10_000, WALL_US + 1_000_000) == [HEARTBEAT]  # the wall clock's beat counts on from here
    assert slow.heartbeat_due_us == 1_010_000
