"""Failures injected into the simulated hardware at run time: PX4's failure injection, in the sim's terms.

Why its own module: MAV_CMD_INJECT_FAILURE (through the MAVLink side) and a test both need one
place that says which unit can fail in which way on this board, and that changes the sensor and
plant models' injected state, kept apart from their SIM_ parameter faults (a parameter read back
does not lie, and clearing an injection leaves a parameter's fault alone; PX4 SITL keeps the two
apart the same way). `SYS_FAILURE_EN` gates it, as in PX4 (INT32, 0 or 1; default 1, as PX4 SITL sets it at boot).

What each unit takes (everything else is unsupported), as PX4 SITL's simulated sensors and its
commander's motor failure injector do it:
- gyro, accelerometer: OK, OFF, STUCK, GARBAGE (noise), WRONG (bias), DRIFT (a growing bias),
  the last three with the SYS_FAIL_G_* / SYS_FAIL_A_* magnitudes (`sensors.ImuModel`);
- magnetometer, barometer: OK, OFF, STUCK (`sensors.Injected`);
- GPS: OK, OFF, STUCK, WRONG;
- motor (instance 1-4, 0 all): OK, OFF: the motor stops (`Plant.set_motors_off`). PX4 also takes
  STUCK and WRONG, which act on its ESC telemetry; this vehicle has none, so they are unsupported.
- arm servo (instance 1 arm X, 2 arm Y, 0 both): OK, STUCK: the servo jams where its arm is
  (`Plant.set_arms_stuck`, SIM_ARM_STUCK's fault). This one is the airframe's own: PX4 has no
  servo failure to inject and answers UNSUPPORTED for its servos.
OK clears what was injected into that unit. Instance 0 is every instance of the unit; an instance
the board does not have is unsupported (PX4's motor injector answers so past its ESC count).
"""

from __future__ import annotations

from enum import Enum

from firmware_sim.sim.hal import Hal
from firmware_sim.sim.sensors import ImuFault, Injected, SensorSuite
from slidequad_fc.params import ParamDef, ParamKind

PARAMS = (
    ParamDef("SYS_FAILURE_EN", 1, 0, 1, "bool",
             "1: failures may be injected at run time (MAV_CMD_INJECT_FAILURE)", kind=ParamKind.INT32),
    ParamDef("SYS_FAIL_G_NOISE", 0.1, 0.0, 10.0, "rad/s",
             "Gyro injected GARBAGE: white noise added, 1-sigma per axis and sample"),
    ParamDef("SYS_FAIL_G_BIAS", 0.1, -10.0, 10.0, "rad/s", "Gyro injected WRONG: bias added to every axis"),
    ParamDef("SYS_FAIL_G_DRIFT", 0.005, -1.0, 1.0, "rad/s/s",
             "Gyro injected DRIFT: a bias on every axis growing at this rate from the injection"),
    ParamDef("SYS_FAIL_A_NOISE", 1.0, 0.0, 100.0, "m/s^2",
             "Accelerometer injected GARBAGE: white noise added, 1-sigma per axis and sample"),
    ParamDef("SYS_FAIL_A_BIAS", 0.5, -100.0, 100.0, "m/s^2",
             "Accelerometer injected WRONG: bias added to every axis"),
    ParamDef("SYS_FAIL_A_DRIFT", 0.02, -10.0, 10.0, "m/s^2/s",
             "Accelerometer injected DRIFT: a bias on every axis growing at this rate from the injection"),

)

MOTOR_COUNT = 4
ARM_COUNT = 2  # arm X, arm Y


class Unit(Enum):
    """The parts of the board a failure can be injected into."""

    GYRO = "gyro"
    ACCEL = "accel"
    MAG = "mag"
    BARO = "baro"
    GPS = "gps"
    MOTOR = "motor"
    ARM_SERVO = "arm servo"


SENSOR_FAILURES = frozenset({Injected.OK, Injected.OFF, Injected.STUCK})
IMU_FAILURES = SENSOR_FAILURES | {Injected.GARBAGE, Injected.WRONG, Injected.DRIFT}
SUPPORTED = {
    Unit.GYRO: IMU_FAILURES,
    Unit.ACCEL: IMU_FAILURES,
    Unit.MAG: SENSOR_FAILURES,
    Unit.BARO: SENSOR_FAILURES,
    Unit.GPS: SENSOR_FAILURES | {Injected.WRONG},
    Unit.MOTOR: frozenset({Injected.OK, Injected.OFF}),
    Unit.ARM_SERVO: frozenset({Injected.OK, Injected.STUCK}),
}
INSTANCES = {Unit.GYRO: 1, Unit.ACCEL: 1, Unit.MAG: 1, Unit.BARO: 1, Unit.GPS: 1, Unit.MOTOR: MOTOR_COUNT,
             Unit.ARM_SERVO: ARM_COUNT}


class Outcome(Enum):
    """What became of an injection request."""

    ACCEPTED = "accepted"
    DISABLED = "disabled"        # SYS_FAILURE_EN is 0
    UNSUPPORTED = "unsupported"  # this board cannot fail that way, or has no such instance


def enabled(sys_failure_en: float) -> bool:
    """Whether a SYS_FAILURE_EN value allows injecting."""
    return sys_failure_en >= 0.5


class FaultInjector:
    """Applies injected failures to the sensor suite and, through the HAL, to the plant."""

    def __init__(self, sensors: SensorSuite, hal: Hal, values: dict[str, float]):
        self._sensors = sensors
        self._hal = hal
        self._motors_off = [False] * MOTOR_COUNT
        self._arms_stuck = [False] * ARM_COUNT
        self.set_params(values)

    def set_params(self, values: dict[str, float]) -> None:
        """Re-read the IMU failures' magnitudes (SYS_FAIL_G_*, SYS_FAIL_A_*): they act from the next sample."""
        imu = self._sensors.imu
        imu.gyro_fault = ImuFault(values["SYS_FAIL_G_NOISE"], values["SYS_FAIL_G_BIAS"], values["SYS_FAIL_G_DRIFT"])
        imu.accel_fault = ImuFault(values["SYS_FAIL_A_NOISE"], values["SYS_FAIL_A_BIAS"], values["SYS_FAIL_A_DRIFT"])

    @property
    def motors_off(self) -> tuple[bool, ...]:
        """Which motors an injected failure has stopped."""
        return tuple(self._motors_off)

    def inject(self, unit: Unit, failure: Injected, instance: int) -> bool:
        """Inject `failure` (OK: clear) into `instance` of `unit` (0: all of them); False, and
        nothing changed, when this board cannot fail that way or has no such instance."""
        if failure not in SUPPORTED[unit] or not 0 <= instance <= INSTANCES[unit]:
            return False
        sensors = self._sensors
        if unit is Unit.GYRO:
            sensors.imu.gyro_injected = failure
        elif unit is Unit.ACCEL:
            sensors.imu.accel_injected = failure
        elif unit is Unit.MAG:
            sensors.mag.injected = failure
        elif unit is Unit.BARO:
            sensors.baro.injected = failure
        elif unit is Unit.GPS:
            sensors.gps.injected = failure
        elif unit is Unit.MOTOR:
            for i in range(MOTOR_COUNT):
                if instance in (0, i + 1):
                    self._motors_off[i] = failure is Injected.OFF
            self._hal.set_motors_off(tuple(self._motors_off))
        else:
            for i in range(ARM_COUNT):
                if instance in (0, i + 1):
                    self._arms_stuck[i] = failure is Injected.STUCK
            self._hal.set_arms_stuck(tuple(self._arms_stuck))
        return True
