"""Health and arming checks (PX4's HealthAndArmingChecks): what SYS_STATUS says and what blocks arming.

Why a module of its own: the ground station's sensor list (SYS_STATUS present / enabled / healthy)
and the arming refusal must tell the same story, and both must come from what the board really
sees, not from a fixed list. `assess` judges, from when each driver last got data, the GPS fix
and the estimator's status, which components exist, which fail their checks, and the failures
that block arming, in PX4's legacy wording ("Preflight Fail: ..."), one per failing component.

The rules, as PX4 applies them:
- a sensor that never delivered is missing ("Gyro Sensor 0 missing"); one silent for
  SENSOR_TIMEOUT_US has no valid data ("No valid data from Gyro 0"). Every sensor is required.
  The arm encoders have no PX4 counterpart: their texts follow the same pattern.
- GPS: a receiver that is silent or has less than a 3-D fix: "GPS fix too low".
- the estimator, while disarmed: an innovation test ratio (as ESTIMATOR_STATUS reports it) above
  PREFLIGHT_TEST_RATIO fails the first of PX4's chain heading, horizontal velocity, vertical
  velocity, horizontal position, height (EKF2's kMinTestRatioPreflight). A ratio that is NaN (no
  measurement fused in the last second) fails too, told as not yet fused: right after boot the
  sensors deliver before the filter uses them, and "ready to arm" must mean the estimate is aided.
  An invalid attitude or position makes its component fail (SYS_STATUS) without a text of its own:
  the commander refuses arming on those with its own reason.
- the arm servos are always present; they fail while the failure detector holds one failed
  (slidequad_fc/failure_detector.py, latched until disarming). Not an arming check: the detector
  judges only in flight, and disarming clears it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from slidequad_fc.messages import EstimatorStatus, HealthComponent, HealthReport

SENSOR_TIMEOUT_US = 1_000_000  # PX4: a sensor whose last sample is older has no valid data
PREFLIGHT_TEST_RATIO = 0.5
GPS_3D_FIX = 3
PREFIX = "Preflight Fail: "

# (text when it never delivered, text when it went silent), PX4's wording for instance 0
SENSOR_TEXTS = {
    HealthComponent.GYRO: ("Gyro Sensor 0 missing", "No valid data from Gyro 0"),
    HealthComponent.ACCEL: ("Accel Sensor 0 missing", "No valid data from Accel 0"),
    HealthComponent.MAG: ("Compass Sensor 0 missing", "No valid data from Compass 0"),
    HealthComponent.BARO: ("barometer 0 missing", "No valid data from Baro 0"),
    HealthComponent.ARM_ENCODERS: ("Arm encoder 0 missing", "No valid data from Arm encoder 0"),
}
GPS_TEXT = "GPS fix too low"
# the estimator's preflight innovation checks, in PX4's order: only the first failing one is told
# (field, text when past the ratio, text when not measured)
INNOVATION_CHECKS = (
    ("mag_ratio", "heading estimate not stable", "heading not fused yet"),
    ("vel_horiz_ratio", "horizontal velocity unstable", "horizontal velocity not fused yet"),
    ("vel_vert_ratio", "vertical velocity unstable", "vertical velocity not fused yet"),
    ("pos_horiz_ratio", "horizontal position unstable", "horizontal position not fused yet"),
    ("pos_vert_ratio", "height estimate not stable", "height not fused yet"),
)


def bit(component: HealthComponent) -> int:
    return 1 << component


def assess(now_us: int, data_us: Mapping[HealthComponent, int | None], gps_fix_type: int | None,
           estimator: EstimatorStatus | None, armed: bool, arm_servo_failed: bool = False) -> HealthReport:
    """The report at `now_us`. `data_us`: when each sensor's driver last got a sample (None:
    never), GPS included (any message, fix or not); `gps_fix_type`: of the latest GPS message;
    `arm_servo_failed`: the failure detector holds an arm servo failed."""
    present = bit(HealthComponent.ARM_SERVOS)
    failing = bit(HealthComponent.ARM_SERVOS) if arm_servo_failed else 0
    failures: list[str] = []
    for component, (missing, no_data) in SENSOR_TEXTS.items():
        last = data_us.get(component)
        if last is not None:
            present |= bit(component)
        if last is None or now_us - last > SENSOR_TIMEOUT_US:
            failing |= bit(component)
            failures.append(PREFIX + (missing if last is None else no_data))
    gps_us = data_us.get(HealthComponent.GPS)
    if gps_us is not None:
        present |= bit(HealthComponent.GPS)
    if gps_us is None or now_us - gps_us > SENSOR_TIMEOUT_US or (gps_fix_type or 0) < GPS_3D_FIX:
        failing |= bit(HealthComponent.GPS)
        failures.append(PREFIX + GPS_TEXT)
    if estimator is not None:
        present |= bit(HealthComponent.ATTITUDE_ESTIMATE) | bit(HealthComponent.POSITION_ESTIMATE)
        if not estimator.attitude_valid:
            failing |= bit(HealthComponent.ATTITUDE_ESTIMATE)
        if not estimator.position_valid:
            failing |= bit(HealthComponent.POSITION_ESTIMATE)
        if not armed:
            for field, unstable, unmeasured in INNOVATION_CHECKS:
                ratio = getattr(estimator, field)
                if math.isnan(ratio) or ratio > PREFLIGHT_TEST_RATIO:
                    failing |= bit(HealthComponent.POSITION_ESTIMATE)
                    failures.append(PREFIX + (unmeasured if math.isnan(ratio) else unstable))
                    break
    else:
        failing |= bit(HealthComponent.ATTITUDE_ESTIMATE) | bit(HealthComponent.POSITION_ESTIMATE)
    return HealthReport(now_us, present, failing, tuple(failures))
