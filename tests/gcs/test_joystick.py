"""The keyboard joystick without a terminal: keys to sticks (steps, limits, spring-back, the held
throttle), the sticks on the wire as QGroundControl scales MANUAL_CONTROL and as a transmitter's
PWM reaches ArduPilot in RC_CHANNELS_OVERRIDE, and a session's stream, mode and arming requests,
each packed and parsed by pymavlink."""

from __future__ import annotations

import pytest

from gcs_scripts import joystick as js
from gcs_scripts.mission_client import mavlink


def test_each_press_moves_its_stick_one_step_up_to_full_deflection():
    panel = js.StickPanel(step=0.25, throttle_step=0.05, spring_s=0.7)
    for n in range(1, 6):
        panel.press("w", 0.01 * n)
    assert panel.sticks(0.05) == js.Sticks(pitch=1.0)  # 5 presses, clamped at full
    panel.press("a", 0.06)
    panel.press("right", 0.06)
    panel.press(",", 0.07)  # yaw the other way: from centre, one step left
    assert panel.sticks(0.07) == js.Sticks(roll=-0.25, pitch=1.0, yaw=-0.25)
    panel.press("s", 0.08)  # against the deflection: the sprung stick pushed the other way
    assert panel.sticks(0.08).pitch == -0.25


def test_spring_sticks_centre_after_the_quiet_time_and_the_throttle_is_held():
    panel = js.StickPanel(spring_s=0.7)
    for key in ("w", "d", ".", "up", "up", "i"):
        panel.press(key, 1.0)
    assert panel.sticks(1.69) == js.Sticks(roll=0.25, pitch=0.25, yaw=0.25, throttle=0.15)
    # a repeat press keeps a stick out; the others go back to centre at 0.7 s
    panel.press("w", 1.5)
    assert panel.sticks(1.7) == js.Sticks(pitch=0.5, throttle=0.15)
    assert panel.sticks(2.2) == js.Sticks(throttle=0.15)
    assert panel.sticks(100.0).throttle == 0.15


def test_space_centres_m_and_x_set_the_throttle_and_no_spring_holds_every_stick():
    panel = js.StickPanel(spring_s=0.0)
    for key in ("w", "a", "left", "k"):
        panel.press(key, 0.0)
    assert panel.sticks(1e6) == js.Sticks(roll=-0.25, pitch=0.25, yaw=-0.25, throttle=0.0)  # throttle floor 0
    for _ in range(30):
        panel.press("up", 0.0)
    assert panel.sticks(0.0).throttle == 1.0
    panel.press(" ", 0.0)
    assert panel.sticks(0.0) == js.Sticks(throttle=1.0)
    panel.press("m", 0.0)
    assert panel.sticks(0.0).throttle == 0.5
    panel.press("x", 0.0)
    assert panel.sticks(0.0).throttle == 0.0
    assert not panel.press("Q", 0.0)


@pytest.mark.parametrize("sticks, axes", [
    (js.Sticks(), (0, 0, 0, 0)),
    (js.Sticks(roll=1.0, pitch=1.0, yaw=1.0, throttle=1.0), (1000, 1000, 1000, 1000)),
    (js.Sticks(roll=-0.25, pitch=-1.0, yaw=-0.5, throttle=0.5), (-1000, -250, 500, -500)),
    (js.Sticks(roll=3.0, pitch=-7.0, yaw=2.0, throttle=-1.0), (-1000, 1000, 0, 1000)),  # clamped
])
def test_manual_control_is_scaled_as_qgroundcontrol_x_pitch_y_roll_z_thrust_r_yaw(sticks, axes):
    assert js.manual_control_axes(sticks) == axes
    mav = mavlink.MAVLink(None, 255, 190)
    packed = js.stick_message(mav, mavlink.MAV_AUTOPILOT_PX4, 1, 1, sticks).pack(mav)
    decoded = mavlink.MAVLink(None).decode(bytearray(packed))
    assert decoded.get_type() == "MANUAL_CONTROL" and decoded.target == 1
    assert (decoded.x, decoded.y, decoded.z, decoded.r, decoded.buttons) == (*axes, 0)


def test_ardupilot_gets_rc_override_pwm_on_its_mapped_channels_and_every_other_channel_ignored():
    sticks = js.Sticks(roll=1.0, pitch=1.0, yaw=-0.5, throttle=0.25)
    values = js.rc_override_channels(sticks)
    # roll full right 1900; pitch forward is low PWM, 1100; throttle a quarter of 1100..1900; yaw half left
    assert values[:4] == [1900, 1100, 1300, 1300]
    assert values[4:8] == [js.UINT16_MAX] * 4 and values[8:] == [0] * 10
    centred = js.rc_override_channels(js.Sticks(), channels=(2, 1, 4, 3))  # RCMAP: roll 2, pitch 1, ...
    assert centred[:4] == [1500, 1500, 1500, 1100]
    mav = mavlink.MAVLink(None, 255, 190)
    packed = js.stick_message(mav, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 1, 1, sticks).pack(mav)
    decoded = mavlink.MAVLink(None).decode(bytearray(packed))
    assert decoded.get_type() == "RC_CHANNELS_OVERRIDE"
    assert [getattr(decoded, f"chan{n}_raw") for n in range(1, 19)] == values


class FakeLink:
    """A pymavlink-like connection: what the session sends is packed and parsed back; `incoming`
    is what it reads."""

    def __init__(self, target_system: int = 1):
        self.mav = mavlink.MAVLink(self, 255, 190)
        self.target_system, self.target_component = target_system, 1
        self.sent: list = []
        self.incoming: list = []
        self._parser = mavlink.MAVLink(None)

    def write(self, data: bytes) -> None:
        self.sent.append(self._parser.decode(bytearray(data)))

    def recv_match(self, blocking=False):
        return self.incoming.pop(0) if self.incoming else None

    def from_vehicle(self, message):
        vehicle = mavlink.MAVLink(None, self.target_system, 1)
        self.incoming.append(self._parser.decode(bytearray(message.pack(vehicle))))

    def of_type(self, kind: str) -> list:
        return [m for m in self.sent if m.get_type() == kind]


def test_a_session_streams_at_its_rate_and_beats_at_1_hz():
    link = FakeLink()
    session = js.JoystickSession(link, mavlink.MAV_AUTOPILOT_PX4, rate_hz=25.0)
    session.key("w", 0.0)
    for n in range(101):  # 0 .. 1 s in 10 ms ticks
        session.tick(n * 0.01)
    sticks = link.of_type("MANUAL_CONTROL")
    assert len(sticks) == 26  # at 0, 40 ms, ... 1000 ms
    assert sticks[0].x == 250 and sticks[-1].x == 0  # the pitch sprang back after 0.7 s
    assert len(link.of_type("HEARTBEAT")) == 2 and link.of_type("HEARTBEAT")[0].type == mavlink.MAV_TYPE_GCS


def test_mode_and_arm_keys_send_do_set_mode_and_arming_and_show_the_answer():
    link = FakeLink()
    session = js.JoystickSession(link, mavlink.MAV_AUTOPILOT_PX4)
    session.key("p", 0.0)
    session.key("A", 0.0)
    commands = link.of_type("COMMAND_LONG")
    assert [(c.command, c.param1, c.param2, c.param3) for c in commands] == [
        (mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3, 0),  # POSCTL
        (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, 0)]
    link.from_vehicle(mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_RESULT_ACCEPTED))
    session.tick(0.1)
    assert session.result == "Position: ACCEPTED"  # each answer shown as it arrives
    link.from_vehicle(mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                                                          mavlink.MAV_RESULT_TEMPORARILY_REJECTED))
    session.tick(0.2)
    assert session.result == "arm: TEMPORARILY_REJECTED"
    # an unanswered request is sent again after RETRY_S, MAX_ATTEMPTS times in all, then given up
    session.key("l", 1.0)
    for n in range(1, 40):
        session.tick(1.0 + 0.1 * n)
    lands = [c for c in link.of_type("COMMAND_LONG") if c.command == mavlink.MAV_CMD_DO_SET_MODE and c.param3 == 6]
    assert len(lands) == js.MAX_ATTEMPTS and session.result == "Land: no answer"


def test_ardupilot_mode_keys_are_arducopter_mode_numbers():
    link = FakeLink()
    session = js.JoystickSession(link, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
    for key in "ptzgrl":
        session.key(key, 0.0)
    assert [c.param2 for c in link.of_type("COMMAND_LONG")] == [5, 2, 0, 4, 6, 9]
    session.tick(0.0)
    assert link.of_type("RC_CHANNELS_OVERRIDE") and not link.of_type("MANUAL_CONTROL")


def test_the_status_line_shows_mode_arming_position_altitude_and_speed():
    link = FakeLink()
    session = js.JoystickSession(link, mavlink.MAV_AUTOPILOT_PX4)
    link.from_vehicle(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 3 << 16,
        mavlink.MAV_STATE_ACTIVE, 3))
    link.from_vehicle(mavlink.MAVLink_local_position_ned_message(1000, 1.5, -2.0, -3.0, 3.0, 4.0, -0.5))
    link.from_vehicle(mavlink.MAVLink_global_position_int_message(1000, 0, 0, 0, 3010, 0, 0, 0, 0))
    other = mavlink.MAVLink(None, 7, 1)  # another vehicle's heartbeat is not ours
    link.incoming.append(mavlink.MAVLink(None).decode(bytearray(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0, 3).pack(other))))
    session.tick(0.0)
    line = session.status_line()
    assert line.startswith("POSCTL") and "ARMED" in line
    assert "NED   1.50  -2.00  -3.00 m" in line and "speed 5.00 m/s" in line and "climb  0.50" in line
    assert "alt   3.01 m" in line
