"""Ground truth, raw IMU telemetry and failure injection over real UDP loopback, in lockstep in-process.

HIL_STATE_QUATERNION against the plant's truth, SCALED_IMU / HIGHRES_IMU against the drivers'
samples and GPS_RAW_INT's extension fields against the receiver's, each message matched by its
timestamp to what a probe task (after the link's tasks, same tick) saw on the bus. Then
MAV_CMD_INJECT_FAILURE as PX4 answers it: DENIED while SYS_FAILURE_EN is 0, ACCEPTED with the
failure taking effect (the GPS driver silent, SYS_STATUS and GPS_RAW_INT saying so, the
estimator failsafe landing a vehicle that loses it in flight; a rotor stopped in the plant; an
arm servo jammed, told by the failure detector), OK restoring, UNSUPPORTED for what this board
cannot fail, one ACK each.
"""

from __future__ import annotations

import functools
import math

import pytest

from firmware_sim import sitl as sitl_module
from firmware_sim.mavlink.vehicle import MavlinkVehicle
from firmware_sim.runtime.clock import FakeClock
from firmware_sim.runtime.scheduler import Task
from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig
from slidequad_fc.frames import GRAVITY_MPS2, rotate_body_to_ned
from slidequad_fc.geodesy import LocalProjection
from tests.mavlink.lockstep_gcs import Gcs, acks, free_udp_port, mavlink, of_type


HOME_AMSL_M = 488.0
ALIGN_S = 8.0
NAN = math.nan
INJECT = mavlink.MAV_CMD_INJECT_FAILURE
GPS, GYRO, MOTOR, SERVO = (mavlink.FAILURE_UNIT_SENSOR_GPS, mavlink.FAILURE_UNIT_SENSOR_GYRO,
                           mavlink.FAILURE_UNIT_SYSTEM_MOTOR, mavlink.FAILURE_UNIT_SYSTEM_SERVO)
OK, OFF, STUCK, GARBAGE, WRONG = (mavlink.FAILURE_TYPE_OK, mavlink.FAILURE_TYPE_OFF, mavlink.FAILURE_TYPE_STUCK,
                                  mavlink.FAILURE_TYPE_GARBAGE, mavlink.FAILURE_TYPE_WRONG)
GPS_BIT = mavlink.MAV_SYS_STATUS_SENSOR_GPS
ACCEL = mavlink.FAILURE_UNIT_SENSOR_ACCEL
DRIFT = 8  # common.xml FAILURE_TYPE_DRIFT, newer than pymavlink 2.4.50's dialect


class Probe:
    """Records, every IMU tick after the link's tasks, what the telemetry was built from."""

    def __init__(self, firmware):
        self.firmware = firmware
        self.truth = {}   # truth time -> (VehicleState, accelerometer's specific force)
        self.imu = {}     # sensor_imu time -> (SensorImu, SensorMag, SensorBaro)
        self.gps = {}     # fix time -> SensorGps

    def __call__(self, now_us: int) -> None:
        bus = self.firmware.bus
        state, truth = bus.latest("vehicle_state_groundtruth"), self.firmware.latest_truth
        if state is not None:
            self.truth[state.timestamp_us] = (state, truth.specific_force_frd_mps2)
        imu = bus.latest("sensor_imu")
        if imu is not None:
            self.imu[imu.timestamp_us] = (imu, bus.latest("sensor_mag"), bus.latest("sensor_baro"))
        gps = bus.latest("sensor_gps")
        if gps is not None:
            self.gps[gps.timestamp_us] = gps


def _vehicle(monkeypatch, profile="px4", params=None):
    port, wall = free_udp_port(), FakeClock()
    monkeypatch.setattr(sitl_module, "MavlinkVehicle",
                        functools.partial(MavlinkVehicle, housekeeping_clock_us=wall.now_us))
    sitl = Sitl(SitlConfig(timing="lockstep", seed=1, params=params or {},
                           link=LinkConfig(profile=profile, default_links=False, listen=(("127.0.0.1", port),))))
    probe = Probe(sitl.firmware)
    sitl.add_task(Task("probe", probe, 250, 1000, 90))
    client = Gcs(sitl, port, wall)
    client.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    client.run(0.1)
    client.probe = probe
    return client


@pytest.fixture
def vehicle(monkeypatch, request):
    """A Gcs (with `.probe`) on a lockstep vehicle; `request.param`: (profile, parameter overrides)."""
    profile, params = getattr(request, "param", ("px4", {}))
    client = _vehicle(monkeypatch, profile, params)
    yield client
    client.close()
    client.sitl.close()


def _px4(**params):
    return pytest.mark.parametrize("vehicle", [("px4", params)], indirect=True)


def _result(replies, command_id=INJECT) -> int:
    (ack,) = acks(replies, command_id)
    return ack.result


def _take_off(vehicle: Gcs, altitude_m: float = 3.0) -> None:
    vehicle.run(ALIGN_S)
    vehicle.command(mavlink.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, HOME_AMSL_M + altitude_m)
    assert _result(vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1),
                   mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == mavlink.MAV_RESULT_ACCEPTED


# ---------------------------------------------------------------------------------- ground truth


def test_ground_truth_comes_only_when_asked_and_is_the_plants_truth_in_mavlink_units(vehicle):
    # GIVEN a GCS link that has asked for nothing: no ground truth, no raw IMU
    replies = vehicle.run(2.0)
    assert not of_type(replies, "HIL_STATE_QUATERNION") and not of_type(replies, "SCALED_IMU")
    assert not of_type(replies, "HIGHRES_IMU")  # PX4 streams it on the onboard link only
    interval = vehicle.command(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION)
    assert of_type(interval, "MESSAGE_INTERVAL")[0].interval_us == -1
    # WHEN it asks for 20 Hz (MAVSDK's set_rate_ground_truth), resting on the ground and then climbing
    replies = vehicle.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,
                              50_000, seconds=1.0)
    assert _result(replies, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL) == mavlink.MAV_RESULT_ACCEPTED
    resting = of_type(replies, "HIL_STATE_QUATERNION")
    _take_off(vehicle)
    climbing = of_type(vehicle.run(2.0), "HIL_STATE_QUATERNION")
    # THEN 20 a second
    assert 38 <= len(climbing) <= 42
    # AND each is the truth of its instant: attitude, rates, position from the origin, velocity
    projection = LocalProjection(vehicle.sitl.firmware.origin)
    for message in resting + climbing:
        state, force = vehicle.probe.truth[message.time_usec]
        point = projection.to_geodetic(*state.position_ned_m)
        assert list(message.attitude_quaternion) == pytest.approx(state.q, abs=1e-7)
        assert (message.rollspeed, message.pitchspeed, message.yawspeed) == pytest.approx(state.rate_frd_radps,
                                                                                          abs=1e-6)
        assert (message.lat, message.lon) == (round(point.lat_deg * 1e7), round(point.lon_deg * 1e7))
        assert message.alt == round(point.alt_m * 1000)
        assert [message.vx, message.vy, message.vz] == [round(v * 100) for v in state.velocity_ned_mps]
        speed_cm = round(math.dist(state.velocity_ned_mps, (0.0, 0.0, 0.0)) * 100)
        assert message.true_airspeed == message.ind_airspeed == speed_cm  # still air
        north, east, down = rotate_body_to_ned(*state.q, *force)
        acceleration_mg = [round(a * 1000 / GRAVITY_MPS2) for a in (north, east, down + GRAVITY_MPS2)]
        assert [message.xacc, message.yacc, message.zacc] == acceleration_mg
    # at rest: on the ground at home, not accelerating (the accelerometer reads -1 g, the truth 0)
    rest = resting[-1]
    assert abs(rest.alt / 1000 - HOME_AMSL_M) < 0.05 and abs(rest.zacc) <= 1
    # climbing: going up, above home
    assert climbing[-1].vz < 0 and climbing[-1].alt > rest.alt + 500
    # WHEN it is stopped (-1), THEN none comes; REQUEST_MESSAGE still answers with one
    vehicle.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, -1)
    assert not of_type(vehicle.run(1.0), "HIL_STATE_QUATERNION")
    replies = vehicle.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION)
    assert _result(replies, mavlink.MAV_CMD_REQUEST_MESSAGE) == mavlink.MAV_RESULT_ACCEPTED
    assert len(of_type(replies, "HIL_STATE_QUATERNION")) == 1


def test_scaled_imu_and_highres_imu_carry_the_drivers_samples(vehicle):
    vehicle.run(1.0)
    # WHEN the GCS asks for SCALED_IMU at PX4's 25 Hz
    vehicle.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_SCALED_IMU, 40_000)
    scaled = of_type(vehicle.run(2.0), "SCALED_IMU")
    assert 48 <= len(scaled) <= 52
    by_ms = {t // 1000: samples for t, samples in vehicle.probe.imu.items()}
    for message in scaled:
        imu, mag, _ = by_ms[message.time_boot_ms]
        # THEN the IMU driver's sample (not the truth) in mG and mrad/s, the compass's in mGauss,
        # truncated as PX4 truncates them; no IMU temperature (0)
        assert [message.xacc, message.yacc, message.zacc] == [int(a * 1000 / GRAVITY_MPS2) for a in imu.accel_frd_mps2]
        assert [message.xgyro, message.ygyro, message.zgyro] == [int(w * 1000) for w in imu.gyro_frd_radps]
        assert [message.xmag, message.ymag, message.zmag] == [int(b * 1000) for b in mag.field_frd_gauss]
        assert message.temperature == 0
    # resting level, over the 2 s (one sample's accel noise is 10 mG): -1 g on z, no rotation, the
    # earth field's 0.47 gauss
    def mean(field):
        return sum(getattr(message, field) for message in scaled) / len(scaled)
    assert abs(mean("zacc") + 1000) < 15 and abs(mean("xacc")) < 15
    last = scaled[-1]
    assert max(map(abs, (last.xgyro, last.ygyro))) < 40
    assert math.hypot(last.xmag, last.ymag, last.zmag) == pytest.approx(1000 * math.hypot(0.21, 0.42), abs=15)
    # WHEN HIGHRES_IMU is requested once, THEN the same drivers' data in SI units, pressure in hPa
    replies = vehicle.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HIGHRES_IMU)
    (highres,) = of_type(replies, "HIGHRES_IMU")
    imu, mag, baro = vehicle.probe.imu[highres.time_usec]
    assert [highres.xacc, highres.yacc, highres.zacc] == pytest.approx(imu.accel_frd_mps2, rel=1e-6)
    assert [highres.xgyro, highres.ygyro, highres.zgyro] == pytest.approx(imu.gyro_frd_radps, rel=1e-6, abs=1e-9)
    assert [highres.xmag, highres.ymag, highres.zmag] == pytest.approx(mag.field_frd_gauss, rel=1e-6)
    assert highres.abs_pressure == pytest.approx(baro.pressure_pa / 100, rel=1e-6)
    assert highres.pressure_alt == pytest.approx(HOME_AMSL_M, abs=0.5)  # the ISA at home
    assert highres.temperature == pytest.approx(baro.temperature_degc, rel=1e-6)
    assert highres.fields_updated & 0x3F == 0x3F  # accelerometer and gyro, always new
    # AND two asked in one tick: the second carries no magnetometer or barometer sample it has not sent
    for _ in range(2):
        vehicle.conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, mavlink.MAVLINK_MSG_ID_HIGHRES_IMU,
                                           0, 0, 0, 0, 0, 0)
    first, second = of_type(vehicle.run(0.02), "HIGHRES_IMU")
    assert first.time_usec == second.time_usec
    assert first.fields_updated == 0x3F | 0x1C0 | 0x1A00 and second.fields_updated == 0x3F


def test_gps_raw_int_extension_fields_are_the_receivers_accuracies(vehicle):
    replies = vehicle.run(3.0)
    for message in of_type(replies, "GPS_RAW_INT"):
        fix = vehicle.probe.gps[message.time_usec]
        # THEN as PX4 fills them: ellipsoid altitude = AMSL (no geoid), accuracies in mm and mm/s
        # from the configured noise (SIM_GPS_XY_NOISE 0.3 m, SIM_GPS_Z_NOISE 0.5 m, SIM_GPS_V_NOISE
        # 0.05 m/s), no heading (yaw 0: "not provided")
        assert message.alt_ellipsoid == message.alt == round(fix.alt_amsl_m * 1000)
        assert (message.h_acc, message.v_acc, message.vel_acc) == (300, 500, 50)
        assert (message.hdg_acc, message.yaw) == (0, 0)
        assert message.fix_type == mavlink.GPS_FIX_TYPE_3D_FIX


@_px4(SIM_GPS_FAIL=1.0)
def test_a_receiver_without_a_fix_reports_its_no_fix_accuracies(vehicle):
    message = of_type(vehicle.run(2.0), "GPS_RAW_INT")[-1]
    assert message.fix_type == mavlink.GPS_FIX_TYPE_NO_FIX
    assert (message.h_acc, message.v_acc, message.vel_acc) == (999_000, 999_000, 999_000)


# ---------------------------------------------------------------------------------- failure injection


@_px4(SYS_FAILURE_EN=0)
def test_injection_is_denied_while_sys_failure_en_is_0_whatever_it_asks(vehicle):
    vehicle.run(2.0)
    for params in ((GPS, OFF, 0), (MOTOR, OFF, 1), (GPS, GARBAGE, 0), (99, OFF, 0)):
        replies = vehicle.command(INJECT, *params)
        # THEN exactly one ACK, DENIED (PX4's link refuses before asking anyone), no text
        assert [a.result for a in acks(replies, INJECT)] == [mavlink.MAV_RESULT_DENIED]
        assert not of_type(replies, "STATUSTEXT")
    # AND nothing failed: fixes keep coming
    raw = of_type(vehicle.run(2.0), "GPS_RAW_INT")
    assert raw and all(m.fix_type == mavlink.GPS_FIX_TYPE_3D_FIX for m in raw)


@_px4(SYS_FAILURE_EN=1.0)
def test_gps_off_silences_the_driver_health_says_so_and_ok_restores_it(vehicle):
    before = of_type(vehicle.run(ALIGN_S), "SYS_STATUS")[-1]
    assert before.onboard_control_sensors_health & GPS_BIT
    # WHEN the GPS is injected off
    replies = vehicle.command(INJECT, GPS, OFF, 0)
    assert [a.result for a in acks(replies, INJECT)] == [mavlink.MAV_RESULT_ACCEPTED]
    last_fix_us = max(vehicle.probe.gps)
    replies = vehicle.run(2.5)
    # THEN the driver gets nothing more
    assert max(vehicle.probe.gps) == last_fix_us
    # AND SYS_STATUS shows the GPS present and unhealthy, GPS_RAW_INT says "no GPS" (PX4's report)
    status = of_type(replies, "SYS_STATUS")[-1]
    assert status.onboard_control_sensors_present & GPS_BIT and not status.onboard_control_sensors_health & GPS_BIT
    raw = of_type(replies, "GPS_RAW_INT")[-1]
    assert (raw.fix_type, raw.satellites_visible, raw.eph) == (mavlink.GPS_FIX_TYPE_NO_GPS, 255, 65535)
    checks = vehicle.command(mavlink.MAV_CMD_RUN_PREARM_CHECKS, seconds=0.2)
    assert "Preflight Fail: GPS fix too low" in [m.text for m in of_type(checks, "STATUSTEXT")]
    # WHEN it is restored (OK), THEN fixes come again and the GPS is healthy
    assert _result(vehicle.command(INJECT, GPS, OK, 0)) == mavlink.MAV_RESULT_ACCEPTED
    replies = vehicle.run(2.0)
    assert max(vehicle.probe.gps) > last_fix_us
    assert of_type(replies, "SYS_STATUS")[-1].onboard_control_sensors_health & GPS_BIT
    assert of_type(replies, "GPS_RAW_INT")[-1].fix_type == mavlink.GPS_FIX_TYPE_3D_FIX


@_px4(SYS_FAILURE_EN=1.0)
def test_gps_off_in_flight_loses_the_position_and_the_failsafe_lands_and_disarms(vehicle):
    # GIVEN a vehicle holding 5 m up (what PX4's failure-injection tests expect: no GPS, no position,
    # the failsafe takes over and lands where it is)
    _take_off(vehicle, 5.0)
    vehicle.run(8.0)
    # WHEN the GPS is injected off
    replies = vehicle.command(INJECT, GPS, OFF, 0, seconds=25.0)
    assert _result(replies) == mavlink.MAV_RESULT_ACCEPTED
    # THEN the estimator failsafe lands it (no position: Land at once, no hold first) and it disarms
    texts = [m.text for m in of_type(replies, "STATUSTEXT")]
    assert texts[:2] == ["Failsafe activated: switching to Land", "Failsafe activated"], texts
    assert "Disarmed by landing" in texts
    assert of_type(replies, "EXTENDED_SYS_STATE")[-1].landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
    # landing blind, near where it was
    north, east, down = vehicle.sitl.firmware.latest_truth.state.position_ned_m
    assert math.hypot(north, east) < 3.0 and down == pytest.approx(0.0, abs=0.05)


@_px4(SYS_FAILURE_EN=1.0)
def test_motor_off_stops_that_rotor_in_the_plant_and_ok_releases_it(vehicle):
    # GIVEN a vehicle hovering 3 m up, asking for the rotor speeds (NAMED_VALUE_FLOAT W1-W4) and the
    # outputs' pulse widths (ACTUATOR_OUTPUT_STATUS) at 50 Hz
    _take_off(vehicle)
    vehicle.run(6.0)
    vehicle.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, 20_000)
    vehicle.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, 20_000)
    # WHEN motor 1 is injected off, for a quarter of a second (about eight motor time constants)
    replies = vehicle.command(INJECT, MOTOR, OFF, 1, seconds=0.26)
    assert [a.result for a in acks(replies, INJECT)] == [mavlink.MAV_RESULT_ACCEPTED]
    assert vehicle.sitl.plant.motors_off == (True, False, False, False)
    # THEN rotor 1 (the truth's speed) has spun down while the others turn
    rotors = _rotor_speeds(replies)
    assert rotors[0] < 0.01 * min(rotors[1:]) and min(rotors[1:]) > 50.0
    # AND its output is at its disarmed pulse (PX4's mixer stops a failed motor so), the others in range
    pulses = of_type(replies, "ACTUATOR_OUTPUT_STATUS")[-1].actuator[:4]
    assert pulses[0] == 900.0 and all(1000.0 < p < 2000.0 for p in pulses[1:]), pulses
    # WHEN it is released (OK, instance 0: all), THEN it follows the controller's command again
    replies = vehicle.command(INJECT, MOTOR, OK, 0, seconds=0.3)
    assert _result(replies) == mavlink.MAV_RESULT_ACCEPTED
    assert vehicle.sitl.plant.motors_off == (False,) * 4
    assert _rotor_speeds(replies)[0] > 50.0
    assert of_type(replies, "ACTUATOR_OUTPUT_STATUS")[-1].actuator[0] > 1000.0


def _rotor_speeds(replies) -> list[float]:
    """The last W1-W4 of the NAMED_VALUE_FLOAT in `replies` [rad/s]."""
    latest = {m.name: m.value for m in of_type(replies, "NAMED_VALUE_FLOAT")}
    return [latest[f"W{i}"] for i in range(1, 5)]


@_px4(SYS_FAILURE_EN=1.0, SQ_CTRL_MODE=1.0)
def test_an_arm_servo_stuck_in_flight_is_detected_and_flown_conventionally_to_its_goal(vehicle):
    # GIVEN a vehicle hovering 3 m up on its arms alone (arm_only control)
    _take_off(vehicle)
    vehicle.run(6.0)
    # WHEN arm X's servo is injected stuck (this airframe's servo failure; instance 1 = arm X)
    replies = vehicle.command(INJECT, SERVO, STUCK, 1)
    assert _result(replies) == mavlink.MAV_RESULT_ACCEPTED
    assert vehicle.sitl.plant.faults[0] == (True, False)
    # AND it is sent 5 m north
    lat = int(round((47.397742 + 5.0 / 111_195.0) * 1e7))
    vehicle.conn.mav.command_int_send(1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_DO_REPOSITION,
                                      0, 0, -1, mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, NAN, lat,
                                      int(8.545594 * 1e7), 3.0)
    replies = vehicle.run(10.0)
    # THEN the arm servo failure detector tells it and falls back to the rotors, which fly it there
    assert "Arm servo X stuck: conventional control" in [m.text for m in of_type(replies, "STATUSTEXT")]
    north, east, down = vehicle.sitl.firmware.latest_truth.state.position_ned_m
    assert abs(north - 5.0) < 0.3 and abs(east) < 0.3 and abs(down + 3.0) < 0.3
    # AND OK releases the servo
    assert _result(vehicle.command(INJECT, SERVO, OK, 0)) == mavlink.MAV_RESULT_ACCEPTED
    assert vehicle.sitl.plant.faults[0] == (False, False)


def _scaled_imu_sd(replies, unit) -> list[float]:
    """Per-axis population standard deviation of SCALED_IMU's gyro (unit GYRO) or accelerometer."""
    fields = ("xgyro", "ygyro", "zgyro") if unit == GYRO else ("xacc", "yacc", "zacc")
    samples = of_type(replies, "SCALED_IMU")
    assert len(samples) >= 140, len(samples)  # 50 Hz over 3 s
    sds = []
    for name in fields:
        values = [getattr(m, name) for m in samples]
        mean = sum(values) / len(values)
        sds.append(math.sqrt(sum((v - mean) ** 2 for v in values) / len(values)))
    return sds


@pytest.mark.slow
@_px4(SYS_FAILURE_EN=1.0)
@pytest.mark.parametrize("unit", [GYRO, ACCEL], ids=["gyro", "accel"])
def test_imu_garbage_in_a_hover_shows_in_scaled_imu_the_vehicle_holds_and_ok_clears_it(vehicle, unit):
    # GIVEN a vehicle hovering 5 m up, streaming SCALED_IMU at 50 Hz (what PX4's IMU failure test reads)
    _take_off(vehicle, 5.0)
    vehicle.run(8.0)
    vehicle.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_SCALED_IMU, 20_000)
    firmware = vehicle.sitl.firmware
    hover_down_m = firmware.latest_truth.state.position_ned_m[2]
    deviations_m = []

    def hover(seconds):  # run, noting the truth's and the estimate's height off the hover every 0.1 s
        replies = []
        for _ in range(round(seconds * 10)):
            replies += vehicle.run(0.1)
            deviations_m.append(max(abs(firmware.latest_truth.state.position_ned_m[2] - hover_down_m),
                                    abs(firmware.bus.latest("vehicle_state").position_ned_m[2] - hover_down_m)))
        return replies

    healthy = _scaled_imu_sd(hover(3.0), unit)
    # WHEN the device is injected GARBAGE (instance 1), THEN ACCEPTED and its noise is in SCALED_IMU
    replies = vehicle.command(INJECT, unit, GARBAGE, 1)
    assert _result(replies) == mavlink.MAV_RESULT_ACCEPTED
    noisy = _scaled_imu_sd(hover(3.0), unit)
    # AND OK clears it
    assert _result(vehicle.command(INJECT, unit, OK, 1)) == mavlink.MAV_RESULT_ACCEPTED
    cleared = _scaled_imu_sd(hover(3.0), unit)
    for axis in range(3):  # PX4's test's check (SCALED_IMU's mrad/s and mG: SYS_FAIL_G_NOISE 0.1, _A_NOISE 1.0)
        assert noisy[axis] > 2 * healthy[axis] > cleared[axis], (healthy, noisy, cleared)
    assert min(noisy) > 0.8 * (100 if unit == GYRO else 1000 / GRAVITY_MPS2)
    # AND the vehicle held its altitude throughout, in truth and in its estimate (PX4's tolerance: 1 m)
    assert max(deviations_m) < 0.5, max(deviations_m)


# The drift is read off the mean of 1 s of samples to 15 %; at the default accel noise (PX4 SIH's
# 0.1 m/s^2) that mean scatters by half the margin, so this test, about the injected offsets and not
# the noise, flies a quieter accelerometer (a flight-grade IMU's 0.03 m/s^2).
@_px4(SYS_FAILURE_EN=1.0, SIM_ACC_NOISE=0.03)
@pytest.mark.parametrize("unit", [GYRO, ACCEL], ids=["gyro", "accel"])
def test_imu_wrong_and_drift_are_accepted_and_reach_the_driver_as_a_bias_and_a_growing_bias(vehicle, unit):
    # GIVEN a vehicle resting on the ground (the probe sees the driver's samples and the truth)
    vehicle.run(1.0)
    probe = vehicle.probe

    def error(since_us):  # mean (sample - truth) per axis of the driver's samples since `since_us`
        rows = []
        for t_us, (imu, _, _) in probe.imu.items():
            if t_us >= since_us and t_us in probe.truth:
                state, force = probe.truth[t_us]
                reading, true = ((imu.gyro_frd_radps, state.rate_frd_radps) if unit == GYRO
                                 else (imu.accel_frd_mps2, force))
                rows.append([r - x for r, x in zip(reading, true)])
        assert len(rows) > 100
        return [sum(c) / len(c) for c in zip(*rows)]

    base = error(0)  # the turn-on bias
    bias, drift = (0.1, 0.005) if unit == GYRO else (0.5, 0.02)  # SYS_FAIL_*_BIAS, SYS_FAIL_*_DRIFT defaults
    # WHEN injected WRONG, THEN ACCEPTED and every axis reads the bias off
    now_us = vehicle.sitl.firmware.latest_truth.state.timestamp_us
    assert _result(vehicle.command(INJECT, unit, WRONG, 1, seconds=1.0)) == mavlink.MAV_RESULT_ACCEPTED
    assert [e - b for e, b in zip(error(now_us + 100_000), base)] == pytest.approx([bias] * 3, abs=0.1 * bias)
    # WHEN injected DRIFT (FAILURE_TYPE 8), THEN ACCEPTED and the bias grows from zero at its rate
    assert _result(vehicle.command(INJECT, unit, DRIFT, 1)) == mavlink.MAV_RESULT_ACCEPTED
    start_us = vehicle.sitl.firmware.latest_truth.state.timestamp_us
    vehicle.run(4.0)
    late = error(start_us + 3_000_000)  # 3 s to 4 s after: 3.5 s of drift on average
    assert [e - b for e, b in zip(late, base)] == pytest.approx([3.5 * drift] * 3, abs=0.15 * 3.5 * drift)
    # AND OK clears it
    assert _result(vehicle.command(INJECT, unit, OK, 0, seconds=1.0)) == mavlink.MAV_RESULT_ACCEPTED
    now_us = vehicle.sitl.firmware.latest_truth.state.timestamp_us
    vehicle.run(1.0)
    assert [e - b for e, b in zip(error(now_us), base)] == pytest.approx([0.0] * 3, abs=0.1 * bias)


@_px4(SYS_FAILURE_EN=1.0)
@pytest.mark.parametrize("params", [
    (GPS, GARBAGE, 0), (GYRO, WRONG, 2), (mavlink.FAILURE_UNIT_SENSOR_MAG, DRIFT, 0), (MOTOR, STUCK, 1), (MOTOR, WRONG, 1), (MOTOR, OFF, 5),
    (mavlink.FAILURE_UNIT_SENSOR_OPTICAL_FLOW, OFF, 0), (mavlink.FAILURE_UNIT_SYSTEM_BATTERY, OFF, 0),
    (mavlink.FAILURE_UNIT_SENSOR_BARO, mavlink.FAILURE_TYPE_SLOW, 0), (SERVO, OFF, 1), (SERVO, STUCK, 3),
    (NAN, OFF, 0), (GPS, OFF, NAN)])
def test_what_this_board_cannot_fail_is_unsupported_with_one_ack(vehicle, params):
    replies = vehicle.command(INJECT, *params)
    assert [a.result for a in acks(replies, INJECT)] == [mavlink.MAV_RESULT_UNSUPPORTED]
    assert vehicle.sitl.plant.motors_off == (False,) * 4 and vehicle.sitl.plant.faults[0] == (False, False)
    assert vehicle.sitl.firmware.sensors.gps.injected.value == "ok"


@pytest.mark.parametrize("vehicle", [("ardupilot", {"SYS_FAILURE_EN": 1.0})], indirect=True)
def test_ardupilot_has_no_inject_failure_command(vehicle):
    assert _result(vehicle.command(INJECT, GPS, OFF, 0)) == mavlink.MAV_RESULT_UNSUPPORTED
