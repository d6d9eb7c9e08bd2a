"""Live-control steps of scenario files: parsing names every mistake, the setpoints on the wire carry
what the step says (type masks as common.xml defines them, a unit quaternion of the Euler angles),
modes are the autopilot's, and steps are judged on what the vehicle showed at their start and end."""

from __future__ import annotations

import math

import pytest

from gcs_scripts import live_steps as ls
from gcs_scripts import scenario
from gcs_scripts.mission_client import mavlink


def steps(text: str, tmp_path) -> list[ls.Step]:
    path = tmp_path / "s.toml"
    path.write_text(text)
    return scenario.load_scenario(path).steps


POSITION = '[[step]]\ntype = "position"\nx = 1\ny = 2\nz = -3\nduration_s = 2\n'


def test_a_step_scenario_loads_its_steps_in_order_with_their_defaults(tmp_path):
    loaded = steps(POSITION + '[[step]]\ntype = "sticks"\nthrottle = 0.5\nmode = "Altitude"\nduration_s = 1\n'
                   'rate_hz = 25\nexpect = { mode = "altctl", min_climb_m = -0.5 }\n', tmp_path)
    assert [s.type for s in loaded] == ["position", "sticks"]
    assert loaded[0].values == {"x": 1.0, "y": 2.0, "z": -3.0} and loaded[0].rate_hz == ls.DEFAULT_RATE_HZ
    assert loaded[1].values == {"throttle": 0.5, "mode": "altitude"} and loaded[1].rate_hz == 25.0
    assert loaded[1].expect == {"mode": "ALTCTL", "min_climb_m": -0.5}


@pytest.mark.parametrize("text, named", [
    ('mission = "m.plan"\n' + POSITION, "a mission or [[step]] tables, not both"),
    ('[[step]]\ntype = "warp"\nduration_s = 1\n', "step[0].type: expected one of"),
    ('[[step]]\ntype = "position"\nx = 1\ny = 2\nduration_s = 1\n', "a position step needs z"),
    ('[[step]]\ntype = "velocity"\nvx = 1\nvy = 0\nvz = 0\n', "needs duration_s"),
    (POSITION + 'vx = 1\n', "unknown key(s) vx for a position step"),
    ('[[step]]\ntype = "sticks"\nthrottle = 1.5\nduration_s = 1\n', "throttle: must be within 0..1"),
    ('[[step]]\ntype = "sticks"\nthrottle = 0.5\nmode = "acro"\nduration_s = 1\n', "mode: expected one of"),
    ('[[step]]\ntype = "velocity"\nvx = 1\nvy = 0\nvz = 0\nyaw_deg = 0\nyaw_rate_dps = 5\nduration_s = 1\n',
     "yaw_deg or yaw_rate_dps, not both"),
    (POSITION + 'expect = { velocity_within_mps = 1 }\n', "unknown key velocity_within_mps for a position step"),
    (POSITION + 'expect = { within_m = -1 }\n', "within_m: must be positive"),
    (POSITION.replace("x = 1", "x = nan"), "step[0].x: expected a number"),
    (POSITION.replace("duration_s = 2", "duration_s = 0"), "duration_s: must be positive"),
    (POSITION + '[expect]\nlanded = true\n', "unknown key(s) expect"),
    ('step = []\n', "must be a non-empty list"),
])
def test_each_mistake_in_a_step_is_named(tmp_path, text, named):
    (tmp_path / "m.plan").write_text("")
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(scenario.ScenarioError) as error:
        scenario.load_scenario(path)
    assert named in str(error.value)


def _decoded(message):
    mav = mavlink.MAVLink(None, 255, 190)
    return mavlink.MAVLink(None).decode(bytearray(message.pack(mav)))


def test_position_and_velocity_steps_send_local_ned_targets_with_only_their_fields_used():
    mav = mavlink.MAVLink(None, 255, 190)
    position = _decoded(ls.setpoint_message(mav, ls.Step("position", 1, values={"x": 1.0, "y": -2.0, "z": -3.0,
                                                                                 "yaw_deg": 90.0}), 1, 1))
    assert position.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert position.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED
    assert (position.x, position.y, position.z) == (1.0, -2.0, -3.0)
    # velocity (8|16|32), acceleration (64|128|256) and yaw rate (2048) ignored: position and yaw used
    assert position.type_mask == 0x09F8 and position.yaw == pytest.approx(math.pi / 2)
    velocity = _decoded(ls.setpoint_message(mav, ls.Step("velocity", 1, values={"vx": 0.5, "vy": 0.0, "vz": -0.25,
                                                                                 "yaw_rate_dps": 10.0}), 1, 1))
    assert (velocity.vx, velocity.vy, velocity.vz) == (0.5, 0.0, -0.25)
    # position (1|2|4), acceleration and yaw (1024) ignored: velocity and yaw rate used
    assert velocity.type_mask == 0x05C7 and velocity.yaw_rate == pytest.approx(math.radians(10.0))
    no_yaw = _decoded(ls.setpoint_message(mav, ls.Step("velocity", 1, values={"vx": 0.0, "vy": 0.0, "vz": 0.0}), 1, 1))
    assert no_yaw.type_mask == 0x0DC7


def test_an_attitude_step_sends_the_unit_quaternion_of_its_angles_and_its_thrust():
    mav = mavlink.MAVLink(None, 255, 190)
    step = ls.Step("attitude", 1, values={"roll_deg": 0.0, "pitch_deg": -5.0, "yaw_deg": 90.0, "thrust": 0.3})
    decoded = _decoded(ls.setpoint_message(mav, step, 1, 1))
    assert decoded.get_type() == "SET_ATTITUDE_TARGET" and decoded.thrust == pytest.approx(0.3)
    assert decoded.type_mask == 0b111  # body rates ignored: attitude and thrust used
    w, x, y, z = decoded.q
    assert math.isclose(w * w + x * x + y * y + z * z, 1.0, rel_tol=1e-6)
    # back to Euler angles (Z-Y-X): roll 0, pitch -5 deg, yaw 90 deg
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(2 * (w * y - z * x))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert (math.degrees(roll), math.degrees(pitch), math.degrees(yaw)) == pytest.approx((0.0, -5.0, 90.0), abs=1e-4)


def test_each_step_flies_in_its_autopilots_mode():
    sticks = ls.Step("sticks", 1, values={"throttle": 0.5})
    assert ls.mode_of(ls.Step("position", 1), ardupilot=False) == (6, 0)  # PX4 OFFBOARD
    assert ls.mode_of(ls.Step("attitude", 1), ardupilot=True) == (4, 0)  # ArduCopter GUIDED
    assert ls.mode_of(sticks, ardupilot=False) == (3, 0) and ls.mode_of(sticks, ardupilot=True) == (5, 0)
    assert ls.mode_of(ls.Step("takeoff", 1), ardupilot=False) is None
    assert ls.custom_mode_of((6, 0), ardupilot=False) == 6 << 16
    assert ls.custom_mode_of((4, 3), ardupilot=False) == (3 << 24) | (4 << 16)
    with pytest.raises(ls.LiveControlError, match="no mode 'stabilize'"):
        ls.mode_of(ls.Step("sticks", 1, values={"mode": "stabilize"}), ardupilot=False)


def _snapshot(ned, velocity=(0.0, 0.0, 0.0), attitude=(0.0, 0.0, 0.0), altitude=2.0, mode="OFFBOARD", armed=True):
    return {"time_s": 1.0, "ned_m": list(ned), "velocity_mps": list(velocity), "attitude_deg": list(attitude),
            "altitude_m": altitude, "mode": mode, "armed": armed}


def test_steps_are_judged_on_the_vehicle_at_their_end_and_a_step_never_flown_fails():
    flown = [ls.Step("position", 1, values={"x": 3.0, "y": 4.0, "z": -2.0},
                     expect={"within_m": 0.5, "min_travel_m": 4.0, "mode": "OFFBOARD"}),
             ls.Step("attitude", 1, values={"roll_deg": 0.0, "pitch_deg": -5.0, "thrust": 0.25},
                     expect={"attitude_within_deg": 1.0, "min_climb_m": -0.1, "armed": True}),
             ls.Step("land", 1, expect={"armed": False})]
    records = [{"start": _snapshot((0.0, 0.0, -2.0)), "end": _snapshot((3.0, 4.3, -2.0))},
               {"start": _snapshot((3.0, 4.3, -2.0)), "end": _snapshot((3.5, 4.3, -1.9), attitude=(0.4, -3.5, 0.0),
                                                                       altitude=1.7)}]
    checks = {c["check"]: c for c in ls.step_checks(flown, records)}
    assert checks["step 0 (position) within_m"]["measured"] == 0.3 and checks["step 0 (position) within_m"]["passed"]
    assert checks["step 0 (position) min_travel_m"]["measured"] == pytest.approx(math.hypot(3.0, 4.3), abs=1e-3)
    assert checks["step 0 (position) mode"]["passed"]
    assert checks["step 1 (attitude) attitude_within_deg"]["measured"] == 1.5
    assert not checks["step 1 (attitude) attitude_within_deg"]["passed"]
    assert checks["step 1 (attitude) min_climb_m"]["measured"] == -0.3
    assert not checks["step 1 (attitude) min_climb_m"]["passed"] and checks["step 1 (attitude) armed"]["passed"]
    assert checks["step 2 (land) armed"] == {"check": "step 2 (land) armed", "expected": False, "measured": None,
                                              "passed": False}
