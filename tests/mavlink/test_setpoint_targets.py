"""The setpoint server and the target feedback builders, in process, against PX4's and ArduCopter's
decoding (firmware_sim/mavlink/setpoint_targets.py says which code each rule comes from).

Every setpoint crosses a real pymavlink MAVLink 2 encoder and decoder, so float32 rounding, NaN and
the header's ids are what a socket would carry; values are exact in float32. The estimate is a
vehicle 20 m up at (10, -5) m, heading 90 deg (east), so a body x is east and a body y south.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.command_position import CommandPositions
from firmware_sim.mavlink.profiles import PROFILES
from firmware_sim.mavlink.setpoint_targets import (SetpointTargets, attitude_target, position_target_global_int,
                                                   position_target_local_ned, stop_target)
from slidequad_fc.frames import quat_from_euler
from slidequad_fc.geodesy import GeodeticPoint, LocalProjection
from slidequad_fc.messages import VehicleState
from slidequad_fc.setpoints import AttitudeTarget, PositionTarget


SYSID, COMPID = 1, 1
NOW_US = 12_345_678
NAN, INF = math.nan, math.inf
ORIGIN = GeodeticPoint(47.397742, 8.545594, 488.0)
HOME = GeodeticPoint(47.397742, 8.545594, 490.0)
LAT_E7, LON_E7 = 473_980_000, 85_460_000
YAW = math.pi / 2
STATE = VehicleState(0, (10.0, -5.0, -20.0), (0.0, 0.0, 0.0), quat_from_euler(0.0, 0.0, YAW), (0.0, 0.0, 0.0),
                     0.0, 0.0, YAW)

T = mavlink
X, Y, Z, VX, VY, VZ, AX, AY, AZ = (getattr(T, f"POSITION_TARGET_TYPEMASK_{axis}_IGNORE")
                                   for axis in ("X", "Y", "Z", "VX", "VY", "VZ", "AX", "AY", "AZ"))
FORCE, YAW_IGN, RATE_IGN = (T.POSITION_TARGET_TYPEMASK_FORCE_SET, T.POSITION_TARGET_TYPEMASK_YAW_IGNORE,
                            T.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
POS, VEL, ACC = X | Y | Z, VX | VY | VZ, AX | AY | AZ
ALL = POS | VEL | ACC | YAW_IGN | RATE_IGN
ROLL_R, PITCH_R, YAW_R = (getattr(T, f"ATTITUDE_TARGET_TYPEMASK_BODY_{axis}_RATE_IGNORE")
                          for axis in ("ROLL", "PITCH", "YAW"))
THROTTLE_IGN, ATT_IGN = T.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE, T.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
LOCAL, LOCAL_OFFSET, BODY, BODY_OFFSET = (T.MAV_FRAME_LOCAL_NED, T.MAV_FRAME_LOCAL_OFFSET_NED, T.MAV_FRAME_BODY_NED,
                                          T.MAV_FRAME_BODY_OFFSET_NED)
GLOBAL, GLOBAL_INT = T.MAV_FRAME_GLOBAL, T.MAV_FRAME_GLOBAL_INT
REL_INT, TERRAIN_INT = T.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, T.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
P, V, A = (1.5, -2.25, -3.0), (0.5, 0.75, -0.25), (0.125, -0.5, 1.0)
Q_UNIT = (0.5, 0.5, 0.5, 0.5)


class Sink:
    """The commander's side: records what it is handed; `accepting` is ArduCopter's guided-mode answer."""

    def __init__(self, accepting: bool | None):
        self.accepting = accepting
        self.asked = 0
        self.targets: list = []

    def accepts_targets(self) -> bool:
        self.asked += 1
        assert self.accepting is not None, "PX4's rules never ask the mode"
        return self.accepting

    def position_target(self, now_us: int, target: PositionTarget) -> None:
        assert now_us == target.timestamp_us == NOW_US
        self.targets.append(target)

    def attitude_target(self, now_us: int, target: AttitudeTarget) -> None:
        assert now_us == target.timestamp_us == NOW_US
        self.targets.append(target)


class Rig:
    def __init__(self, profile: str, *, home: GeodeticPoint | None = HOME, estimate: VehicleState | None = STATE,
                 accepting: bool | None = None):
        self.sink = Sink(accepting if accepting is not None or profile == "px4" else True)
        self.texts: list[tuple[int, str]] = []
        self.server = SetpointTargets(SYSID, COMPID, profile=PROFILES[profile], sink=self.sink,
                                      estimate=lambda: estimate, positions=CommandPositions(ORIGIN, lambda: home),
                                      status_text=lambda severity, text: self.texts.append((severity, text)))
        self._encoder = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self._decoder = mavlink.MAVLink(None)

    def send(self, msg) -> list:
        """`msg` over the wire into the server; what the sink got from it."""
        before = len(self.sink.targets)
        wire = self._decoder.decode(bytearray(msg.pack(self._encoder)))
        self.server.handle(wire, ("udp", 1), NOW_US)
        return self.sink.targets[before:]

    def one(self, msg):
        got = self.send(msg)
        assert len(got) == 1, got
        return got[0]


def local(mask, frame=LOCAL, p=P, v=V, a=A, yaw=0.5, yaw_rate=-0.25, target=(SYSID, COMPID)):
    return mavlink.MAVLink_set_position_target_local_ned_message(0, *target, frame, mask, *p, *v, *a, yaw, yaw_rate)


def global_int(mask, frame=GLOBAL_INT, lat=LAT_E7, lon=LON_E7, alt=500.0, v=V, a=A, yaw=0.5, yaw_rate=-0.25,
               target=(SYSID, COMPID)):
    return mavlink.MAVLink_set_position_target_global_int_message(0, *target, frame, mask, lat, lon, alt, *v, *a,
                                                                  yaw, yaw_rate)


def attitude(mask, q=Q_UNIT, rates=(0.25, -0.5, 0.75), thrust=0.625, target=(SYSID, COMPID)):
    return mavlink.MAVLink_set_attitude_target_message(0, *target, mask, q, *rates, thrust)


def same(actual, expected):
    """Tuples equal component by component, NaN where NaN is expected (exactly, or to 1e-9)."""
    assert len(actual) == len(expected)
    for a, e in zip(actual, expected):
        assert (math.isnan(a) and math.isnan(e)) or a == pytest.approx(e, abs=1e-9), (actual, expected)


def ned_of_global(lat_e7, lon_e7, alt_amsl_m):
    return LocalProjection(ORIGIN).to_ned(lat_e7 / 1e7, lon_e7 / 1e7, alt_amsl_m)


N3 = (NAN, NAN, NAN)


# ------------------------------------------------------------------------------------------ PX4

@pytest.mark.parametrize("mask, position, velocity, acceleration", [
    (VEL | ACC, P, N3, N3),                      # position
    (POS | ACC, N3, V, N3),                      # velocity
    (POS | VEL, N3, N3, A),                      # acceleration
    (ACC, P, V, N3),                             # position, velocity feed-forward
    (0, P, V, A),                                # position, velocity and acceleration feed-forward
    (Z | VX | VY | ACC, (P[0], P[1], NAN), (NAN, NAN, V[2]), N3),  # each ignore bit is its own component
])
def test_px4_local_ned_takes_each_component_its_ignore_bit_leaves(mask, position, velocity, acceleration):
    rig = Rig("px4")
    target = rig.one(local(mask))
    same(target.position_ned_m, position)
    same(target.velocity_ned_mps, velocity)
    same(target.acceleration_ned_mps2, acceleration)
    assert (target.yaw_rad, target.yaw_rate_radps) == (0.5, -0.25)
    assert rig.texts == []


def test_px4_yaw_and_yaw_rate_are_not_controlled_when_ignored():
    rig = Rig("px4")
    same((rig.one(local(VEL | ACC | YAW_IGN)).yaw_rad,), (NAN,))
    same((rig.one(local(VEL | ACC | RATE_IGN)).yaw_rate_radps,), (NAN,))


def test_px4_body_ned_rotates_velocity_and_acceleration_by_the_heading_and_drops_the_position():
    rig = Rig("px4")
    target = rig.one(local(0, BODY, v=(2.0, 1.0, -0.5), a=(0.5, 0.0, 0.25)))
    same(target.position_ned_m, N3)                # a position in the body frame is not flown
    same(target.velocity_ned_mps, (-1.0, 2.0, -0.5))  # forward is east, right is south, z along gravity
    same(target.acceleration_ned_mps2, (0.0, 0.5, 0.25))
    assert target.yaw_rad == 0.5                  # the yaw stays absolute


def test_px4_mavsdk_velocity_body_with_yaw_rate():
    """MAVSDK's Offboard.set_velocity_body: BODY_NED, type_mask 1479 (velocity and yaw rate used)."""
    target = Rig("px4").one(local(1479, BODY, v=(1.0, 0.0, -0.5), yaw_rate=0.25))
    same(target.velocity_ned_mps, (0.0, 1.0, -0.5))
    same((target.yaw_rad, target.yaw_rate_radps), (NAN, 0.25))


def test_px4_body_ned_counts_an_ignored_component_of_a_used_vector_as_zero():
    rig = Rig("px4")
    target = rig.one(local(POS | VY | ACC, BODY, v=(2.0, 9.0, 1.0)))
    same(target.velocity_ned_mps, (0.0, 2.0, 1.0))
    same(target.acceleration_ned_mps2, N3)


def test_px4_body_ned_without_an_estimate_is_dropped():
    rig = Rig("px4", estimate=None)
    assert rig.send(local(POS | ACC, BODY)) == []


@pytest.mark.parametrize("frame", [LOCAL_OFFSET, BODY_OFFSET, GLOBAL, mavlink.MAV_FRAME_LOCAL_ENU])
def test_px4_refuses_the_local_frames_it_does_not_support_with_a_critical_text(frame):
    rig = Rig("px4")
    assert rig.send(local(VEL | ACC, frame)) == []
    assert rig.texts == [(mavlink.MAV_SEVERITY_CRITICAL,
                          f"SET_POSITION_TARGET_LOCAL_NED coordinate frame {frame} unsupported")]


def test_px4_refuses_a_force_setpoint_but_not_the_force_bit_without_an_acceleration():
    rig = Rig("px4")
    assert rig.send(local(POS | VEL | FORCE)) == []
    assert rig.texts == [(mavlink.MAV_SEVERITY_CRITICAL, "SET_POSITION_TARGET_LOCAL_NED force not supported")]
    same(rig.one(local(0xFF8 & ~(YAW_IGN | RATE_IGN))).position_ned_m, P)  # QGC-style mask: force bit, accel ignored


def test_px4_drops_a_setpoint_that_controls_nothing():
    rig = Rig("px4")
    assert rig.send(local(POS | VEL | ACC)) == []
    assert rig.texts == [(mavlink.MAV_SEVERITY_CRITICAL, "SET_POSITION_TARGET_LOCAL_NED invalid")]
    assert rig.send(global_int(POS | VEL | ACC)) == []
    assert len(rig.texts) == 1  # the global one says nothing


def test_px4_a_non_finite_value_in_a_used_field_is_not_controlled():
    rig = Rig("px4")
    target = rig.one(local(ACC, p=(NAN, 1.0, INF), v=(1.0, -INF, 0.0), yaw=INF))
    same(target.position_ned_m, (NAN, 1.0, NAN))
    same(target.velocity_ned_mps, (1.0, NAN, 0.0))
    same((target.yaw_rad,), (NAN,))
    assert rig.send(local(VEL | ACC, p=(NAN, NAN, NAN))) == []  # then nothing is controlled


def test_px4_takes_setpoints_in_every_mode_and_never_asks():
    rig = Rig("px4")
    rig.one(local(VEL | ACC))
    rig.one(global_int(VEL | ACC))
    rig.one(attitude(0))
    assert rig.sink.asked == 0


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
@pytest.mark.parametrize("addressed, taken", [((SYSID, COMPID), True), ((0, 0), True), ((SYSID, 0), True),
                                              ((0, COMPID), True), ((2, COMPID), False), ((SYSID, 2), False)])
def test_only_setpoints_for_this_system_and_component_are_taken(profile, addressed, taken):
    rig = Rig(profile)
    for msg in (local(VEL | ACC, target=addressed), global_int(VEL | ACC, target=addressed),
                attitude(0, target=addressed)):
        assert len(rig.send(msg)) == (1 if taken else 0)


def test_px4_global_int_altitude_is_amsl():
    target = Rig("px4").one(global_int(ACC))
    same(target.position_ned_m, ned_of_global(LAT_E7, LON_E7, 500.0))
    assert target.position_ned_m[2] == pytest.approx(ORIGIN.alt_m - 500.0)
    same(target.velocity_ned_mps, V)


def test_px4_global_relative_altitude_is_above_home_and_waits_for_a_home():
    target = Rig("px4").one(global_int(VEL | ACC, REL_INT, alt=15.0))
    assert target.position_ned_m[2] == pytest.approx(ORIGIN.alt_m - (HOME.alt_m + 15.0))
    rig = Rig("px4", home=None)
    assert rig.send(global_int(VEL | ACC, REL_INT)) == [] and rig.texts == []


def test_px4_global_terrain_altitude_needs_a_terrain_estimate_it_does_not_have():
    rig = Rig("px4")
    assert rig.send(global_int(VEL | ACC, TERRAIN_INT)) == [] and rig.texts == []


@pytest.mark.parametrize("frame", [GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, LOCAL])
def test_px4_refuses_a_global_position_in_another_frame(frame):
    rig = Rig("px4")
    assert rig.send(global_int(VEL | ACC, frame)) == []
    assert rig.texts == [(mavlink.MAV_SEVERITY_CRITICAL,
                          f"SET_POSITION_TARGET_GLOBAL_INT invalid coordinate frame {frame}")]


def test_px4_global_int_uses_the_position_only_when_no_axis_is_ignored_and_the_frame_only_then():
    rig = Rig("px4")
    target = rig.one(global_int(Z | ACC, frame=LOCAL))
    same(target.position_ned_m, N3)
    same(target.velocity_ned_mps, V)
    assert rig.texts == []


def test_px4_global_int_out_of_range_latitude_is_dropped():
    assert Rig("px4").send(global_int(VEL | ACC, lat=910_000_000)) == []


def test_px4_attitude_with_thrust():
    target = Rig("px4").one(attitude(ROLL_R | PITCH_R))
    assert target.attitude_wxyz == Q_UNIT and target.thrust == 0.625 and not target.thrust_is_climb_rate
    same(target.body_rates_frd_radps, (NAN, NAN, 0.75))  # the yaw rate is a feed-forward


def test_px4_normalises_the_quaternion_and_drops_a_zero_or_non_finite_one():
    rig = Rig("px4")
    same(rig.one(attitude(0, q=(2.0, 0.0, 0.0, 0.0))).attitude_wxyz, (1.0, 0.0, 0.0, 0.0))
    same(rig.one(attitude(0, q=(1.0, 1.0, 1.0, 1.0))).attitude_wxyz, Q_UNIT)
    for q in ((0.0, 0.0, 0.0, 0.0), (0.0005, 0.0, 0.0, 0.0), (NAN, 0.0, 0.0, 1.0), (INF, 0.0, 0.0, 0.0)):
        assert rig.send(attitude(0, q=q)) == []


def test_px4_body_rates_when_the_attitude_is_ignored():
    rig = Rig("px4")
    target = rig.one(attitude(ATT_IGN))
    assert target.attitude_wxyz is None
    same(target.body_rates_frd_radps, (0.25, -0.5, 0.75))
    same(rig.one(attitude(ATT_IGN | YAW_R)).body_rates_frd_radps, (0.25, -0.5, NAN))
    assert rig.send(attitude(ATT_IGN | ROLL_R)) == []  # no attitude, no roll and pitch rates: nothing
    assert rig.send(attitude(ATT_IGN | ROLL_R | PITCH_R | YAW_R)) == []


def test_px4_thrust_is_normalised_clamped_zero_when_ignored_and_never_non_finite():
    rig = Rig("px4")
    assert rig.one(attitude(THROTTLE_IGN)).thrust == 0.0
    assert rig.one(attitude(0, thrust=1.5)).thrust == 1.0
    assert rig.one(attitude(0, thrust=-0.25)).thrust == 0.0
    assert rig.one(attitude(32, thrust=0.625)).thrust == 0.0  # THRUST_BODY_SET: thrust_body, read as zeros here
    assert rig.send(attitude(0, thrust=NAN)) == []


# ----------------------------------------------------------------------------------- ArduCopter

def test_ardupilot_drops_every_setpoint_outside_guided_unread():
    rig = Rig("ardupilot", accepting=False)
    for msg in (local(VEL | ACC), local(ALL, frame=99), global_int(VEL | ACC), attitude(THROTTLE_IGN)):
        assert rig.send(msg) == []
    assert rig.sink.asked == 4


@pytest.mark.parametrize("mask, position, velocity, acceleration", [
    (VEL | ACC, P, N3, N3),         # position
    (POS | ACC, N3, V, N3),         # velocity
    (POS, N3, V, A),                # velocity and acceleration
    (POS | VEL, N3, N3, A),         # acceleration
    (ACC, P, V, N3),                # position and velocity
    (0, P, V, A),                   # position, velocity and acceleration
])
def test_ardupilot_local_ned_accepted_combinations(mask, position, velocity, acceleration):
    target = Rig("ardupilot").one(local(mask))
    same(target.position_ned_m, position)
    same(target.velocity_ned_mps, velocity)
    same(target.acceleration_ned_mps2, acceleration)
    assert (target.yaw_rad, target.yaw_rate_radps) == (0.5, -0.25)


@pytest.mark.parametrize("mask", [VEL,              # position and acceleration
                                  POS | VEL | ACC,  # nothing
                                  X | VEL | ACC,    # one position bit ignores the whole position: nothing left
                                  POS | VEL | FORCE])  # a force
def test_ardupilot_any_other_combination_stops(mask):
    assert Rig("ardupilot").one(local(mask)) == stop_target(NOW_US)


def test_ardupilot_stop_brakes_to_zero_velocity_and_holds_the_heading():
    stop = stop_target(NOW_US)
    same(stop.position_ned_m, N3)
    assert stop.velocity_ned_mps == stop.acceleration_ned_mps2 == (0.0, 0.0, 0.0)
    assert stop.yaw_rate_radps == 0.0 and math.isnan(stop.yaw_rad)


def test_ardupilot_local_offset_is_from_the_current_position_as_qgc_changes_altitude():
    target = Rig("ardupilot").one(local(0xFFF8, LOCAL_OFFSET, p=(0.0, 0.0, -5.0)))  # QGC: 5 m up
    same(target.position_ned_m, (10.0, -5.0, -25.0))
    same(target.velocity_ned_mps, N3)
    same((target.yaw_rad, target.yaw_rate_radps), (NAN, NAN))


@pytest.mark.parametrize("frame", [BODY, BODY_OFFSET])
def test_ardupilot_body_frames_are_offsets_turned_by_the_heading_with_a_relative_yaw(frame):
    target = Rig("ardupilot").one(local(0, frame, p=(2.0, 1.0, -1.0), v=(1.0, 0.5, 0.25), a=(0.5, 0.0, 0.0),
                                        yaw=0.5, yaw_rate=0.25))
    same(target.position_ned_m, (10.0 - 1.0, -5.0 + 2.0, -21.0))
    same(target.velocity_ned_mps, (-0.5, 1.0, 0.25))
    same(target.acceleration_ned_mps2, (0.0, 0.5, 0.0))
    assert target.yaw_rad == pytest.approx(YAW + 0.5)
    assert math.isnan(target.yaw_rate_radps)  # a relative heading is held: the rate is unused


def test_ardupilot_relative_yaw_wraps():
    target = Rig("ardupilot").one(local(VEL | ACC, BODY, p=(0.0, 0.0, 0.0), yaw=3.0))
    assert target.yaw_rad == pytest.approx(YAW + 3.0 - 2.0 * math.pi)


def test_ardupilot_local_ned_is_about_the_origin_and_its_yaw_absolute():
    target = Rig("ardupilot", estimate=None).one(local(VEL | ACC))
    same(target.position_ned_m, P)
    assert target.yaw_rad == 0.5


@pytest.mark.parametrize("frame", [LOCAL_OFFSET, BODY, BODY_OFFSET])
def test_ardupilot_an_offset_without_an_estimate_stops(frame):
    assert Rig("ardupilot", estimate=None).one(local(VEL | ACC, frame)) == stop_target(NOW_US)


@pytest.mark.parametrize("frame", [GLOBAL_INT, mavlink.MAV_FRAME_LOCAL_ENU, 99])
def test_ardupilot_an_unsupported_local_frame_stops(frame):
    assert Rig("ardupilot").one(local(VEL | ACC, frame)) == stop_target(NOW_US)


@pytest.mark.parametrize("v, stops", [((999.0, 0.0, 0.0), False), ((0.0, -1001.0, 0.0), True),
                                      ((NAN, 0.0, 0.0), True), ((0.0, 0.0, INF), True)])
def test_ardupilot_velocity_sanity(v, stops):
    target = Rig("ardupilot").one(local(POS | ACC, v=v))
    assert (target == stop_target(NOW_US)) == stops
    if not stops:
        same(target.velocity_ned_mps, v)


@pytest.mark.parametrize("msg", [local(VEL | ACC, p=(NAN, 0.0, 0.0)), local(POS | VEL, a=(0.0, INF, 0.0)),
                                 local(VEL | ACC, yaw=NAN), local(POS | ACC, yaw_rate=INF)])
def test_ardupilot_any_other_non_finite_value_it_would_use_stops(msg):
    assert Rig("ardupilot").one(msg) == stop_target(NOW_US)


def test_ardupilot_a_non_finite_value_it_ignores_does_not_matter():
    target = Rig("ardupilot").one(local(VEL | ACC | YAW_IGN | RATE_IGN, v=(NAN, NAN, NAN), yaw=NAN, yaw_rate=NAN))
    same(target.position_ned_m, P)


@pytest.mark.parametrize("frame, alt_amsl_m", [(GLOBAL, 500.0), (GLOBAL_INT, 500.0),
                                               (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, HOME.alt_m + 500.0),
                                               (REL_INT, HOME.alt_m + 500.0)])
def test_ardupilot_global_altitude_frames(frame, alt_amsl_m):
    target = Rig("ardupilot").one(global_int(VEL | ACC | YAW_IGN, frame))
    same(target.position_ned_m, ned_of_global(LAT_E7, LON_E7, alt_amsl_m))
    same((target.yaw_rad, target.yaw_rate_radps), (NAN, -0.25))


def test_ardupilot_global_position_and_velocity_drops_the_acceleration_and_keeps_yaw_absolute():
    target = Rig("ardupilot").one(global_int(0))
    same(target.velocity_ned_mps, V)
    same(target.acceleration_ned_mps2, N3)
    assert target.yaw_rad == 0.5


@pytest.mark.parametrize("frame", [BODY, LOCAL, mavlink.MAV_FRAME_MISSION])
def test_ardupilot_a_global_position_in_no_altitude_frame_stops(frame):
    assert Rig("ardupilot").one(global_int(ACC, frame)) == stop_target(NOW_US)


@pytest.mark.parametrize("frame, home", [(TERRAIN_INT, HOME), (mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, HOME),
                                         (REL_INT, None)])
def test_ardupilot_a_global_position_it_cannot_resolve_is_dropped_alone_and_stops_with_a_velocity(frame, home):
    rig = Rig("ardupilot", home=home)
    assert rig.send(global_int(VEL | ACC, frame)) == []
    assert rig.one(global_int(ACC, frame)) == stop_target(NOW_US)


@pytest.mark.parametrize("lat, lon", [(910_000_000, LON_E7), (LAT_E7, -1_800_000_001)])
def test_ardupilot_global_latitude_longitude_out_of_range_stops(lat, lon):
    assert Rig("ardupilot").one(global_int(VEL | ACC, lat=lat, lon=lon)) == stop_target(NOW_US)


def test_ardupilot_global_velocity_only_takes_any_frame_and_a_force_stops():
    target = Rig("ardupilot").one(global_int(POS | ACC, frame=LOCAL))
    same(target.velocity_ned_mps, V)
    assert Rig("ardupilot").one(global_int(POS | VEL | FORCE)) == stop_target(NOW_US)


def test_ardupilot_attitude_thrust_is_a_climb_rate_demand():
    rig = Rig("ardupilot")
    target = rig.one(attitude(0))
    assert target.attitude_wxyz == Q_UNIT and target.thrust_is_climb_rate and target.thrust == 0.625
    assert target.body_rates_frd_radps == (0.25, -0.5, 0.75)  # with an attitude: rate feed-forward
    assert rig.one(attitude(0, thrust=1.5)).thrust == 1.0
    assert rig.one(attitude(0, thrust=-1.0)).thrust == 0.0
    assert rig.one(attitude(0, thrust=NAN)).thrust == 0.5  # ArduPilot constrains a NaN to the middle: hold


def test_ardupilot_attitude_ignored_rates_all_or_none():
    rig = Rig("ardupilot")
    rates = rig.one(attitude(ATT_IGN))
    assert rates.attitude_wxyz is None and rates.body_rates_frd_radps == (0.25, -0.5, 0.75)
    level = rig.one(attitude(ATT_IGN | ROLL_R | PITCH_R | YAW_R))
    assert level.attitude_wxyz is None and level.body_rates_frd_radps == (0.0, 0.0, 0.0)
    assert rig.one(attitude(YAW_R)) == stop_target(NOW_US)
    assert rig.one(attitude(ATT_IGN, rates=(NAN, 0.0, 0.0))) == stop_target(NOW_US)


@pytest.mark.parametrize("scale, stops", [(1.0, False), (1.0004, False), (1.001, True), (0.0, True)])
def test_ardupilot_quaternion_must_be_of_unit_length(scale, stops):
    target = Rig("ardupilot").one(attitude(ROLL_R | PITCH_R | YAW_R, q=tuple(scale * c for c in Q_UNIT)))
    assert (target == stop_target(NOW_US)) == stops
    if not stops:
        same(target.attitude_wxyz, Q_UNIT)


def test_ardupilot_throttle_ignored_stops():
    assert Rig("ardupilot").one(attitude(THROTTLE_IGN)) == stop_target(NOW_US)


def test_ardupilot_a_nan_quaternion_stops():
    assert Rig("ardupilot").one(attitude(0, q=(NAN, 0.0, 0.0, 1.0))) == stop_target(NOW_US)


# ------------------------------------------------------------------------------------- feedback

def over_the_wire(msg):
    encoder, decoder = mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID), mavlink.MAVLink(None)
    return decoder.decode(bytearray(msg.pack(encoder)))


def test_px4_position_target_local_ned_flags_every_uncontrolled_component():
    target = PositionTarget(0, P, (NAN, NAN, V[2]), N3, 0.5, NAN)
    msg = over_the_wire(position_target_local_ned(target, NOW_US, PROFILES["px4"]))
    assert msg.get_type() == "POSITION_TARGET_LOCAL_NED"
    assert (msg.time_boot_ms, msg.coordinate_frame) == (NOW_US // 1000, LOCAL)
    assert msg.type_mask == VX | VY | ACC | RATE_IGN
    same((msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, msg.afx, msg.yaw, msg.yaw_rate),
         (*P, NAN, NAN, V[2], NAN, 0.5, NAN))


@pytest.mark.parametrize("target, mask, fields", [
    (PositionTarget(0, P, yaw_rad=0.5), VEL | ACC | YAW_IGN | RATE_IGN, (*P, 0, 0, 0, 0, 0, 0)),
    (PositionTarget(0, P, V), YAW_IGN | RATE_IGN, (*P, *V, 0, 0, 0)),
    (PositionTarget(0, P, V, A), YAW_IGN | RATE_IGN, (*P, *V, *A)),
    (PositionTarget(0, velocity_ned_mps=V), POS | YAW_IGN | RATE_IGN, (0, 0, 0, *V, 0, 0, 0)),
    (stop_target(0), POS | YAW_IGN | RATE_IGN, (0,) * 9),
    (PositionTarget(0, acceleration_ned_mps2=A), POS | VEL | YAW_IGN | RATE_IGN, (0, 0, 0, 0, 0, 0, *A)),
])
def test_ardupilot_position_target_local_ned_reports_its_guided_submode(target, mask, fields):
    msg = over_the_wire(position_target_local_ned(target, NOW_US, PROFILES["ardupilot"]))
    assert (msg.coordinate_frame, msg.type_mask) == (LOCAL, mask)
    same((msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz), fields)
    assert (msg.yaw, msg.yaw_rate) == (0.0, 0.0)


def test_no_target_no_feedback():
    for profile in ("px4", "ardupilot"):
        assert position_target_local_ned(None, NOW_US, PROFILES[profile]) is None
        assert position_target_global_int(None, LocalProjection(ORIGIN), NOW_US, PROFILES[profile]) is None
        assert attitude_target(None, NOW_US, PROFILES[profile]) is None
    assert position_target_local_ned(PositionTarget(0), NOW_US, PROFILES["ardupilot"]) is None


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_position_target_global_int_is_the_destination_amsl_in_frame_global(profile):
    position = (120.0, -45.0, -30.0)
    msg = over_the_wire(position_target_global_int(PositionTarget(0, position, V, yaw_rad=0.5),
                                                   LocalProjection(ORIGIN), NOW_US, PROFILES[profile]))
    assert (msg.time_boot_ms, msg.coordinate_frame) == (NOW_US // 1000, GLOBAL)
    north, east, down = ned_of_global(msg.lat_int, msg.lon_int, msg.alt)
    assert (north, east) == (pytest.approx(120.0, abs=0.01), pytest.approx(-45.0, abs=0.01))  # 1e-7 deg ~ 1 cm
    assert msg.alt == pytest.approx(ORIGIN.alt_m + 30.0, abs=1e-4)
    if profile == "px4":
        assert msg.type_mask == 0
        same((msg.vx, msg.vy, msg.vz, msg.afx, msg.yaw, msg.yaw_rate), (*V, NAN, 0.5, NAN))
    else:
        assert msg.type_mask == 0xFDF8  # VEL | ACC | YAW | YAW_RATE | 0xF000, force bit clear
        assert (msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz, msg.yaw, msg.yaw_rate) == (0.0,) * 8


def test_position_target_global_int_needs_a_horizontal_position():
    velocity_only = PositionTarget(0, velocity_ned_mps=V)
    assert position_target_global_int(velocity_only, LocalProjection(ORIGIN), NOW_US, PROFILES["px4"]) is None


def test_attitude_target_reports_everything_with_type_mask_zero():
    target = AttitudeTarget(0, Q_UNIT, (NAN, NAN, 0.75), 0.625)
    px4 = over_the_wire(attitude_target(target, NOW_US, PROFILES["px4"]))
    assert (px4.time_boot_ms, px4.type_mask, tuple(px4.q), px4.thrust) == (NOW_US // 1000, 0, Q_UNIT, 0.625)
    same((px4.body_roll_rate, px4.body_pitch_rate, px4.body_yaw_rate), (NAN, NAN, 0.75))
    ardupilot = over_the_wire(attitude_target(target, NOW_US, PROFILES["ardupilot"]))
    assert (ardupilot.body_roll_rate, ardupilot.body_pitch_rate, ardupilot.body_yaw_rate) == (0.0, 0.0, 0.75)
    rates_only = over_the_wire(attitude_target(AttitudeTarget(0, None, (0.25, 0.0, 0.0), 0.5), NOW_US,
                                               PROFILES["px4"]))
    assert tuple(rates_only.q) == (0.0, 0.0, 0.0, 0.0) and rates_only.body_roll_rate == 0.25
