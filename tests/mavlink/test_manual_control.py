"""MANUAL_CONTROL and RC_CHANNELS_OVERRIDE as PX4 and ArduPilot read them, in process: pymavlink
messages packed and parsed (so the sender's ids come from the header) and handed to the server
with a fake sink and fake time."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.emulator_params import default_store
from firmware_sim.mavlink.manual_control import ManualControlServer, mode_switch_position
from slidequad_fc.manual_input import InputSource, SourceKind


SYSID, COMPID = 1, 1
PEER = ("127.0.0.1", 14550)
PX4, ARDUPILOT = mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
KEEP, RELEASE_HIGH = 0xFFFF, 0xFFFE


class Sink:
    def __init__(self):
        self.inputs, self.modes = [], []

    def manual_input(self, now_us, sample, source):
        self.inputs.append((now_us, sample, source))

    def select_mode(self, now_us, custom_mode):
        self.modes.append((now_us, custom_mode))


class Bench:
    def __init__(self, autopilot: int, **params):
        self.store = default_store()
        for name, value in params.items():
            self.store.set(name, value)
        self.sink = Sink()
        self.texts, self.failsafes = [], []
        self.server = ManualControlServer(SYSID, COMPID, autopilot, self.store, self.sink, lambda peer: 1,
                                          lambda severity, text, target: self.texts.append((severity, text)),
                                          lambda now_us, failing: self.failsafes.append(failing))

    def send(self, message, now_us: int = 0, src: int = 255):
        encoder = mavlink.MAVLink(None, srcSystem=src, srcComponent=mavlink.MAV_COMP_ID_MISSIONPLANNER)
        (decoded,) = mavlink.MAVLink(None).parse_buffer(message.pack(encoder))
        self.server.handle(decoded, PEER, now_us)

    @property
    def last(self):
        return self.sink.inputs[-1][1]


def manual(x=0, y=0, z=500, r=0, target=SYSID):
    return mavlink.MAVLink_manual_control_message(target, x, y, z, r, 0)


def override(*channels, target=SYSID):
    values = list(channels) + [KEEP] * (8 - len(channels)) if len(channels) <= 8 else list(channels)
    values += [0] * (18 - len(values))
    return mavlink.MAVLink_rc_channels_override_message(target, 0, *values)


# ------------------------------------------------------------------ PX4
def test_px4_manual_control_is_qgcs_scaling_from_the_peers_mavlink_instance():
    bench = Bench(PX4)
    bench.send(manual(x=500, y=-250, z=750, r=1000), 7)
    ((now_us, sample, source),) = bench.sink.inputs
    assert now_us == 7 and source == InputSource(SourceKind.MAVLINK, 1)
    assert (sample.pitch, sample.roll, sample.throttle, sample.yaw) == (0.5, -0.25, 0.75, 1.0)
    assert sample.mode_slot is None


def test_px4_takes_manual_control_for_us_or_everyone_only():
    bench = Bench(PX4)
    bench.send(manual(target=0))
    bench.send(manual(target=SYSID))
    bench.send(manual(target=SYSID + 1))
    assert len(bench.sink.inputs) == 2


def test_px4_clamps_sticks_beyond_their_range():
    bench = Bench(PX4)
    bench.send(manual(x=2000, y=-32000, z=-400, r=1001))
    sample = bench.last
    assert (sample.pitch, sample.roll, sample.throttle, sample.yaw) == (1.0, -1.0, 0.0, 1.0)
    bench.send(manual(z=1500))
    assert bench.last.throttle == 1.0


def test_px4_flies_no_rc_override_without_a_radio_calibration_and_reports_no_rc_channels():
    bench = Bench(PX4)
    bench.send(override(1900, 1900, 1900, 1900))
    assert bench.sink.inputs == [] and bench.server.rc_channels(0) is None


# ------------------------------------------------------------------ ArduPilot: who is listened to
def test_ardupilot_takes_sticks_only_from_sysid_mygcs():
    bench = Bench(ARDUPILOT)
    bench.send(override(1900), src=1)
    bench.send(manual(x=100), src=1)
    assert bench.sink.inputs == []
    bench.send(override(1900))
    assert len(bench.sink.inputs) == 1
    bench.store.set("SYSID_MYGCS", 1)
    bench.send(override(1100), src=1)
    assert bench.last.roll == -1.0


def test_ardupilot_manual_control_must_name_us_exactly_and_a_negative_thrust_is_dropped():
    bench = Bench(ARDUPILOT)
    bench.send(manual(target=0))
    bench.send(manual(z=-1))
    assert bench.sink.inputs == []
    bench.send(manual(x=1000, y=500, z=500, r=-1000))
    pwm = bench.server.channels_pwm(0)
    assert pwm[:4] == [1700, 1100, 1500, 1100]       # roll, pitch (forward is low), throttle, yaw
    sample = bench.last
    assert sample.pitch == 1.0 and sample.yaw == -1.0
    assert sample.roll == pytest.approx((4500 * (1700 - 1520) // 380) / 4500)


def test_ardupilot_manual_control_int16_max_releases_its_channel():
    bench = Bench(ARDUPILOT)
    bench.send(manual(r=300))
    bench.send(manual(r=0x7FFF))
    assert bench.server.channels_pwm(0)[3] == 0 and bench.last.yaw == 0.0


def test_ardupilot_rcmap_moves_the_sticks_channels():
    bench = Bench(ARDUPILOT, RCMAP_ROLL=2, RCMAP_PITCH=1)
    bench.send(manual(y=1000))
    assert bench.server.channels_pwm(0)[1] == 1900 and bench.last.roll == 1.0


# ------------------------------------------------------------------ ArduPilot: the override rules
def test_ardupilot_sticks_from_channels_with_dead_zones_about_trim():
    bench = Bench(ARDUPILOT)
    bench.send(override(1519, 1100, 1130, 1520))
    sample = bench.last
    assert (sample.roll, sample.pitch, sample.throttle, sample.yaw) == (0.0, 1.0, 0.0, 0.0)  # all in dead zones
    bench.send(override(1900, 1900, 1900, 1900))
    sample = bench.last
    assert (sample.roll, sample.pitch, sample.throttle, sample.yaw) == (1.0, -1.0, 1.0, 1.0)
    bench.send(override(2500, 600, 3000, 2100))       # out of range: clamped like RC_Channel does
    sample = bench.last
    assert (sample.roll, sample.pitch, sample.throttle, sample.yaw) == (1.0, 1.0, 1.0, 1.0)
    assert all(math.isfinite(v) for v in (sample.roll, sample.pitch, sample.yaw, sample.throttle))


def test_ardupilot_override_uint16_max_keeps_and_zero_releases_channels_one_to_eight():
    bench = Bench(ARDUPILOT)
    bench.send(override(1600, 1600))
    bench.send(override(KEEP, 0))
    assert bench.server.channels_pwm(0)[:2] == [1600, 0]


def test_ardupilot_override_channels_nine_on_ignore_zero_and_uint16_max_and_release_on_max_minus_one():
    bench = Bench(ARDUPILOT)
    values = [KEEP] * 8 + [1700] * 10
    bench.send(override(*values))
    bench.send(override(*([KEEP] * 8 + [0, KEEP, RELEASE_HIGH] + [1200] * 7)))
    pwm = bench.server.channels_pwm(0)
    assert pwm[8:11] == [1700, 1700, 0] and pwm[11:] == [1200] * 7


def test_ardupilot_overrides_expire_after_rc_override_time():
    bench = Bench(ARDUPILOT)
    bench.send(override(1600), 0)
    assert bench.server.channels_pwm(2_999_999)[0] == 1600
    assert bench.server.channels_pwm(3_000_000)[0] == 0
    forever = Bench(ARDUPILOT, RC_OVERRIDE_TIME=-1)
    forever.send(override(1600), 0)
    assert forever.server.channels_pwm(10**9)[0] == 1600
    off = Bench(ARDUPILOT, RC_OVERRIDE_TIME=0)
    off.send(override(1600), 0)
    assert off.server.channels_pwm(0)[0] == 0


# ------------------------------------------------------------------ ArduPilot: the mode switch
def test_mode_switch_bands_are_arducopters():
    edges = {1230: 0, 1231: 1, 1360: 1, 1361: 2, 1490: 2, 1491: 3, 1620: 3, 1621: 4, 1749: 4, 1750: 5, 2199: 5}
    assert {pwm: mode_switch_position(pwm) for pwm in edges} == edges
    assert mode_switch_position(800) is None and mode_switch_position(2200) is None and mode_switch_position(801) == 0


def test_mavproxy_switch_selects_the_fltmode_after_the_debounce():
    bench = Bench(ARDUPILOT, FLTMODE6=5, FLTMODE2=16)
    bench.send(override(0, 0, 0, 0, 1815), 0)        # MAVProxy's `switch 6`: channel 5 only
    bench.server.update(0)
    bench.server.update(199_999)
    assert bench.sink.modes == []
    bench.server.update(200_000)
    assert bench.sink.modes == [(200_000, 5)]
    bench.server.update(400_000)
    assert bench.sink.modes == [(200_000, 5)]        # a position is selected once
    bench.send(override(0, 0, 0, 0, 1295), 500_000)  # `switch 2`
    assert bench.last.mode_slot == 5
    bench.server.update(500_000)
    bench.server.update(700_000)
    assert bench.sink.modes[-1] == (700_000, 16)


def test_mode_switch_follows_fltmode_ch_and_none_with_zero():
    bench = Bench(ARDUPILOT, FLTMODE_CH=6, FLTMODE1=3)
    bench.send(override(0, 0, 0, 0, 1815, 1165), 0)
    bench.server.update(0)
    bench.server.update(200_000)
    assert bench.sink.modes == [(200_000, 3)]
    off = Bench(ARDUPILOT, FLTMODE_CH=0)
    off.send(override(0, 0, 0, 0, 1815), 0)
    off.server.update(0)
    off.server.update(300_000)
    assert off.sink.modes == []


# ------------------------------------------------------------------ ArduPilot: radio failsafe, RC_CHANNELS
def test_radio_failsafe_when_the_frames_stop_and_its_clearing():
    bench = Bench(ARDUPILOT)
    bench.send(override(1500, 1500, 1500, 1500), 0)
    bench.server.update(999_999)
    assert bench.failsafes == []
    bench.server.update(1_000_000)                  # RC_FS_TIMEOUT
    assert bench.failsafes == [True] and bench.texts == [(mavlink.MAV_SEVERITY_WARNING, "Radio Failsafe")]
    bench.send(override(1500, 1500, 1500, 1500), 1_100_000)
    assert bench.failsafes == [True, False] and bench.texts[-1][1] == "Radio Failsafe Cleared"


def test_radio_failsafe_on_low_throttle_frames_blocks_the_mode_switch():
    bench = Bench(ARDUPILOT, FLTMODE1=9)
    for t in range(3):
        bench.send(override(1500, 1500, 900, 1500, 1100), t)
    assert bench.failsafes == [True]
    bench.server.update(0)
    bench.server.update(300_000)
    assert bench.sink.modes == []


def test_rc_channels_reports_the_channels_as_arducopter_sees_them():
    bench = Bench(ARDUPILOT)
    bench.send(override(1500, 1400, 1100, 1500, 1815), 0)
    message = bench.server.rc_channels(2_500_000)
    assert message.get_type() == "RC_CHANNELS" and message.time_boot_ms == 2500
    assert (message.chancount, message.chan1_raw, message.chan2_raw, message.chan5_raw, message.chan6_raw) == (
        5, 1500, 1400, 1815, 0)
    assert message.rssi == 255
    assert bench.server.rc_channels(3_000_000).chancount == 0   # expired
