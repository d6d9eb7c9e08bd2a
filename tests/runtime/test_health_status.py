"""SYS_STATUS, ESTIMATOR_STATUS and arming against what really happens: sensor faults and EKF divergence.

A lockstep vehicle on the ground (no link: the telemetry builders are called directly); faults are
set with the SIM_ parameters through the parameter store, as PARAM_SET does; the health checks
themselves (slidequad_fc.health) also alone, on made-up inputs.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.profiles import PROFILES
from firmware_sim.mavlink.telemetry import TelemetryBuilder
from firmware_sim.runtime.firmware import ARMING_DENIED_HEALTH, ARMING_DENIED_NO_STATE
from firmware_sim.runtime.pacing import LOCKSTEP
from firmware_sim.sitl import Sitl, SitlConfig
from slidequad_fc import health
from slidequad_fc.events import Severity, StatusText
from slidequad_fc.geodesy import LocalProjection
from slidequad_fc.messages import EstimatorStatus, HealthComponent

RATIO_FIELDS = ("vel_ratio", "pos_horiz_ratio", "pos_vert_ratio", "mag_ratio")
SENSOR_BITS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
               | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
               | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_AHRS)


class Vehicle:
    """A lockstep vehicle with its telemetry builder and the events it sends."""

    def __init__(self, **params):
        self.sitl = Sitl(SitlConfig(timing=LOCKSTEP, seed=1, params=params))
        self.firmware = self.sitl.firmware
        self.telemetry = TelemetryBuilder(self.firmware, None, PROFILES["px4"], LocalProjection(self.firmware.origin))
        self.events: list = []
        self.firmware.event_listeners.append(self.events.append)

    def run(self, seconds: float) -> None:
        self.sitl.run_for(seconds)

    def set(self, name: str, value: float) -> None:
        self.firmware.store.set(name, value)

    def sys_status(self):
        return self.telemetry.sys_status(self.sitl.now_us())

    def estimator_status(self):
        return self.telemetry.estimator_status(self.sitl.now_us())

    def arm(self):
        self.events.clear()
        return self.firmware.arm(self.sitl.now_us())

    def texts(self) -> list[str]:
        return [e.text for e in self.events if isinstance(e, StatusText) and e.severity is Severity.CRITICAL]

    def run_until_healthy(self, limit_s: float = 15.0) -> None:
        for _ in range(int(limit_s / 0.25)):
            self.run(0.25)
            if self.sys_status().onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK:
                return
        raise AssertionError(f"not healthy after {limit_s} s: {self.firmware.bus.latest('health_report')}")


@pytest.fixture(scope="module")
def vehicle():
    v = Vehicle()
    v.run(8.0)
    yield v
    v.sitl.close()


def _healthy(status, bits: int) -> bool:
    return status.onboard_control_sensors_health & bits == bits


def test_a_healthy_vehicle_on_the_ground_reports_every_sensor_healthy_and_small_ratios(vehicle):
    status = vehicle.sys_status()
    # every sensor present, enabled and healthy; PREARM_CHECK in the health field only (PX4)
    assert status.onboard_control_sensors_present & SENSOR_BITS == SENSOR_BITS
    assert status.onboard_control_sensors_enabled & SENSOR_BITS == SENSOR_BITS
    assert _healthy(status, SENSOR_BITS | mavlink.MAV_SYS_STATUS_PREARM_CHECK)
    assert not status.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    # the loops that fly only armed: present, not enabled while disarmed
    assert status.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    assert not status.onboard_control_sensors_enabled & mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    estimator = vehicle.estimator_status()
    # measured (seed 1, 8 s on the ground): vel 0.17, pos 0.11, height 0.12, heading 0.07
    for name in RATIO_FIELDS:
        assert 0.0 < getattr(estimator, name) < 0.5, name
    assert math.isnan(estimator.hagl_ratio) and math.isnan(estimator.tas_ratio)  # no such sensors
    # 1-sigma from the covariance: 0.06 m horizontal, 0.013 m vertical
    assert 0.01 < estimator.pos_horiz_accuracy < 0.3 and 0.001 < estimator.pos_vert_accuracy < 0.1
    expected = (mavlink.ESTIMATOR_ATTITUDE | mavlink.ESTIMATOR_VELOCITY_HORIZ | mavlink.ESTIMATOR_VELOCITY_VERT
                | mavlink.ESTIMATOR_POS_HORIZ_REL | mavlink.ESTIMATOR_POS_HORIZ_ABS | mavlink.ESTIMATOR_POS_VERT_ABS
                | mavlink.ESTIMATOR_PRED_POS_HORIZ_REL | mavlink.ESTIMATOR_PRED_POS_HORIZ_ABS)
    assert estimator.flags == expected


FAULTS = [
    ("SIM_GYRO_FAIL", mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO, "Preflight Fail: No valid data from Gyro 0"),
    ("SIM_ACC_FAIL", mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL, "Preflight Fail: No valid data from Accel 0"),
    ("SIM_MAG_FAIL", mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG, "Preflight Fail: No valid data from Compass 0"),
    ("SIM_BARO_FAIL", mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE, "Preflight Fail: No valid data from Baro 0"),
    ("SIM_GPS_FAIL", mavlink.MAV_SYS_STATUS_SENSOR_GPS, "Preflight Fail: GPS fix too low"),
    ("SIM_ENC_FAIL", 0, "Preflight Fail: No valid data from Arm encoder 0"),
]


@pytest.mark.parametrize("param, bit, text", FAULTS, ids=[f[0] for f in FAULTS])
def test_a_sensor_fault_shows_unhealthy_and_refuses_arming_until_cleared(vehicle, param, bit, text):
    vehicle.run_until_healthy()
    # WHEN the sensor fails (PARAM_SET of its SIM_ fault) and its data goes stale
    vehicle.set(param, 1.0)
    vehicle.run(1.5)
    status = vehicle.sys_status()
    # THEN SYS_STATUS says so: still present and enabled, not healthy; no PREARM_CHECK
    if bit:
        assert status.onboard_control_sensors_present & bit and status.onboard_control_sensors_enabled & bit
        assert not status.onboard_control_sensors_health & bit
    assert not status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    # AND arming is refused with PX4's texts: the failure (critical), then the reason
    result = vehicle.arm()
    assert not result.accepted and result.reason == ARMING_DENIED_HEALTH
    assert text in vehicle.texts(), vehicle.texts()
    assert not vehicle.firmware.armed
    # WHEN the fault is cleared THEN the sensor is healthy again and arming is accepted
    vehicle.set(param, 0.0)
    vehicle.run_until_healthy()
    assert _healthy(vehicle.sys_status(), bit or mavlink.MAV_SYS_STATUS_PREARM_CHECK)
    assert vehicle.arm().accepted, vehicle.texts()
    assert vehicle.firmware.disarm(vehicle.sitl.now_us()).accepted


def test_a_gps_jump_drives_the_position_ratio_past_one_flags_a_glitch_and_blocks_arming(vehicle):
    vehicle.run_until_healthy()
    # WHEN every fix jumps 20 m north (inside EKF_RESET_S: the EKF rejects them)
    vehicle.set("SIM_GPS_GLITCH_N", 20.0)
    vehicle.run(1.0)
    estimator = vehicle.estimator_status()
    # THEN the horizontal position ratio is far beyond the gate, GPS_GLITCH is set, the position
    # estimate stops being valid and aided, the velocity stays consistent
    assert estimator.pos_horiz_ratio > 1.0 and estimator.flags & mavlink.ESTIMATOR_GPS_GLITCH
    assert estimator.vel_ratio < 0.5
    assert not estimator.flags & mavlink.ESTIMATOR_POS_HORIZ_REL
    status = vehicle.sys_status()
    assert not status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    assert _healthy(status, mavlink.MAV_SYS_STATUS_SENSOR_GPS)  # the receiver itself is fine
    result = vehicle.arm()
    assert not result.accepted and "Preflight Fail: horizontal position unstable" in vehicle.texts()
    # WHEN the glitch ends THEN the ratios decay back (tau 0.5 s) and the vehicle may arm
    vehicle.set("SIM_GPS_GLITCH_N", 0.0)
    vehicle.run_until_healthy()
    estimator = vehicle.estimator_status()
    assert estimator.pos_horiz_ratio < 0.5 and not estimator.flags & mavlink.ESTIMATOR_GPS_GLITCH


def test_a_biased_baro_drives_the_height_ratio_past_one(vehicle):
    vehicle.run_until_healthy()
    vehicle.set("SIM_BARO_GLITCH", 5.0)
    vehicle.run(1.0)
    estimator = vehicle.estimator_status()
    assert estimator.pos_vert_ratio > 1.0 and estimator.pos_horiz_ratio < 0.5
    assert not estimator.flags & mavlink.ESTIMATOR_GPS_GLITCH  # the fixes are fine
    assert not vehicle.arm().accepted and "Preflight Fail: height estimate not stable" in vehicle.texts()
    vehicle.set("SIM_BARO_GLITCH", 0.0)
    vehicle.run_until_healthy(30.0)


@pytest.mark.parametrize("param, bit, text", [
    ("SIM_MAG_FAIL", mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG, "Preflight Fail: Compass Sensor 0 missing"),
    ("SIM_GYRO_FAIL", mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO, "Preflight Fail: Gyro Sensor 0 missing"),
    ("SIM_BARO_FAIL", mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE, "Preflight Fail: barometer 0 missing"),
])
def test_a_sensor_dead_from_boot_is_missing_enabled_and_unhealthy(param, bit, text):
    v = Vehicle(**{param: 1.0})
    try:
        v.run(3.0)
        status = v.sys_status()
        # PX4: a required sensor that is missing shows enabled and unhealthy, not present
        assert not status.onboard_control_sensors_present & bit
        assert status.onboard_control_sensors_enabled & bit and not status.onboard_control_sensors_health & bit
        assert not v.arm().accepted and text in v.texts()
        # (no estimate without it: the attitude is not valid, and nothing crashed)
        if param != "SIM_BARO_FAIL":
            assert not v.estimator_status().flags & mavlink.ESTIMATOR_ATTITUDE
        if param == "SIM_GYRO_FAIL":  # not even forced: there is no state to fly on
            assert v.firmware.arm(v.sitl.now_us(), force=True) == (False, ARMING_DENIED_NO_STATE)
    finally:
        v.sitl.close()


# ----------------------------------------------------------------------------- the checks alone
HEALTHY_RATIOS = dict(vel_horiz_ratio=0.1, vel_vert_ratio=0.1, pos_horiz_ratio=0.1, pos_vert_ratio=0.1, mag_ratio=0.1)


def _status(**fields) -> EstimatorStatus:
    return EstimatorStatus(0, True, True, True, True, True, True, **(HEALTHY_RATIOS | fields))


def _all_fresh(now_us: int) -> dict:
    return dict.fromkeys(health.SENSOR_TEXTS.keys() | {HealthComponent.GPS}, now_us)


def test_checks_tell_missing_from_silent_and_need_a_3d_fix():
    now = 5_000_000
    data = _all_fresh(now)
    assert health.assess(now, data, 3, _status(), armed=False).arming_failures == ()
    data[HealthComponent.ACCEL] = None
    data[HealthComponent.MAG] = now - health.SENSOR_TIMEOUT_US - 1
    report = health.assess(now, data, 2, _status(), armed=False)
    assert report.arming_failures == ("Preflight Fail: Accel Sensor 0 missing",
                                      "Preflight Fail: No valid data from Compass 0",
                                      "Preflight Fail: GPS fix too low")
    assert not report.present >> HealthComponent.ACCEL & 1 and report.present >> HealthComponent.MAG & 1
    assert report.failing == health.bit(HealthComponent.ACCEL) | health.bit(HealthComponent.MAG) | \
        health.bit(HealthComponent.GPS)


def test_innovation_checks_apply_disarmed_only_first_in_px4_order_and_an_unmeasured_one_fails():
    now = 1_000_000
    data = _all_fresh(now)
    status = _status(vel_horiz_ratio=0.6, pos_vert_ratio=0.9)
    report = health.assess(now, data, 3, status, armed=False)
    assert report.arming_failures == ("Preflight Fail: horizontal velocity unstable",)
    assert report.failing == health.bit(HealthComponent.POSITION_ESTIMATE)
    assert health.assess(now, data, 3, status, armed=True).failing == 0
    assert health.assess(now, data, 3, _status(mag_ratio=0.5), armed=False).arming_failures == ()


def test_a_vehicle_whose_filter_has_not_fused_a_source_yet_is_not_ready_to_arm():
    # GIVEN every sensor delivering, but no GPS position fused in the last second (just after boot)
    now = 1_000_000
    report = health.assess(now, _all_fresh(now), 3, _status(pos_horiz_ratio=math.nan), armed=False)
    # THEN arming is blocked, told as not yet fused rather than as unstable
    assert report.arming_failures == ("Preflight Fail: horizontal position not fused yet",)
    assert report.failing == health.bit(HealthComponent.POSITION_ESTIMATE)
