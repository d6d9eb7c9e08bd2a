"""The output driver: which actuator each of the board's six outputs drives, and its pulse width.

PX4's output functions (`PWM_MAIN_FUNCn`): 101-104 motor 1-4 (this airframe's rotors), 201-202
servo 1-2 (its arm X and arm Y servos), 301-306 "Peripheral via Actuator Set 1-6" (the values
of MAV_CMD_DO_SET_ACTUATOR, set index 0), 0 disabled; a function this airframe lacks (motor 5,
servo 3...) drives nothing. Out of the box the outputs are motors 1-4 and servos 1-2, in order.

What the actuators get follows the mapping: a rotor no output drives gets no command (it stops),
an arm servo no output drives holds its centre (0 m), whatever the flight code commands; the
flight code's own command is still what it published (so the arm failure detector sees a servo
that does not follow, as it would on a real board).

Each output's pulse width [us], as PX4 reports it in ACTUATOR_OUTPUT_STATUS: disarmed, every
output is at its disarmed value `PWM_MAIN_DISn`; armed, a motor at MIN + w / CA_W_MAX (MAX - MIN)
(a motor stopped by an injected failure at its disarmed value, as PX4's mixer puts it), a servo
at MIN + (d / CA_ARM_STROKE + 1) / 2 (MAX - MIN) (centre between MIN and MAX), an actuator-set
output at MIN + (v + 1) / 2 (MAX - MIN) with v clamped to [-1, 1], or its disarmed value while
the value was never set; a disabled output at its disarmed value. DO_SET_ACTUATOR's NaN leaves a
value unchanged, and a value is held until changed (PX4's FunctionActuatorSet).
"""

from __future__ import annotations

import math

from slidequad_fc.messages import ActuatorCommand
from slidequad_fc.params import ParamDef, ParamKind

OUTPUT_COUNT = 6
MOTOR_1, SERVO_1, ACTUATOR_SET_1 = 101, 201, 301  # PX4's OutputFunction numbers
MOTOR_COUNT, SERVO_COUNT, ACTUATOR_SET_COUNT = 4, 2, 6
DEFAULT_FUNCTIONS = (101, 102, 103, 104, 201, 202)
MOTOR_DISARMED_US, SERVO_DISARMED_US = 900, 1500  # a servo rests at its centre, as the arms do disarmed

PARAMS = (
    *(ParamDef(f"PWM_MAIN_FUNC{n}", function, 0, ACTUATOR_SET_1 + ACTUATOR_SET_COUNT - 1, "",
               f"Output {n} function: 0 off, 101-104 motor, 201-202 arm servo X/Y, 301-306 actuator set 1-6",
               kind=ParamKind.INT32)
      for n, function in enumerate(DEFAULT_FUNCTIONS, 1)),
    *(ParamDef(f"PWM_MAIN_DIS{n}", MOTOR_DISARMED_US if function < SERVO_1 else SERVO_DISARMED_US, 800, 2200,
               "us", f"Output {n} pulse while disarmed or unset", kind=ParamKind.INT32)
      for n, function in enumerate(DEFAULT_FUNCTIONS, 1)),
    *(ParamDef(f"PWM_MAIN_MIN{n}", 1000, 800, 1400, "us", f"Output {n} pulse at the bottom of its range",
               kind=ParamKind.INT32) for n in range(1, OUTPUT_COUNT + 1)),
    *(ParamDef(f"PWM_MAIN_MAX{n}", 2000, 1600, 2200, "us", f"Output {n} pulse at the top of its range",
               kind=ParamKind.INT32) for n in range(1, OUTPUT_COUNT + 1)),
)


def _clamp(value: float, low: float, high: float) -> float:
    return max(low, min(high, value))


class OutputDriver:
    """The outputs' functions and ranges (the PWM_MAIN_ parameters) and the actuator-set values."""

    def __init__(self, values: dict[str, float]):
        self._actuator_set = [math.nan] * ACTUATOR_SET_COUNT
        self.set_params(values)

    def set_params(self, values: dict[str, float]) -> None:
        self.functions = tuple(int(values[f"PWM_MAIN_FUNC{n}"]) for n in range(1, OUTPUT_COUNT + 1))
        self._disarmed_us = tuple(int(values[f"PWM_MAIN_DIS{n}"]) for n in range(1, OUTPUT_COUNT + 1))
        self._min_us = tuple(int(values[f"PWM_MAIN_MIN{n}"]) for n in range(1, OUTPUT_COUNT + 1))
        self._max_us = tuple(int(values[f"PWM_MAIN_MAX{n}"]) for n in range(1, OUTPUT_COUNT + 1))
        self._w_max_radps = values["CA_W_MAX"]
        self._stroke_m = values["CA_ARM_STROKE"]

    @property
    def actuator_set(self) -> tuple[float, ...]:
        """The six actuator-set values (NaN: never set)."""
        return tuple(self._actuator_set)

    def set_actuators(self, values: tuple[float, ...]) -> None:
        """DO_SET_ACTUATOR of set index 0: each finite value replaces its actuator's, NaN leaves it."""
        for i, value in enumerate(values[:ACTUATOR_SET_COUNT]):
            if math.isfinite(value):
                self._actuator_set[i] = value

    def drive(self, command: ActuatorCommand) -> ActuatorCommand:
        """What the actuators get of `command`: a rotor or arm no output drives gets 0 (stopped, centred)."""
        functions = self.functions
        rotors = tuple(w if MOTOR_1 + i in functions else 0.0 for i, w in enumerate(command.rotor_speed_radps))
        arms = tuple(d if SERVO_1 + i in functions else 0.0 for i, d in enumerate(command.arm_displacement_m))
        if rotors == command.rotor_speed_radps and arms == command.arm_displacement_m:
            return command
        return ActuatorCommand(command.timestamp_us, rotors, arms, command.rotor_delta_radps)

    def pulse_widths_us(self, command: ActuatorCommand, armed: bool,
                        motors_off: tuple[bool, ...]) -> tuple[float, ...]:
        """Each output's pulse width [us] for the flight code's `command` (see the module notes)."""
        return tuple(self._pulse_us(n, command, armed, motors_off) for n in range(OUTPUT_COUNT))

    def _pulse_us(self, n: int, command: ActuatorCommand, armed: bool, motors_off: tuple[bool, ...]) -> float:
        function, low, high = self.functions[n], self._min_us[n], self._max_us[n]
        if not armed:
            return float(self._disarmed_us[n])
        if MOTOR_1 <= function < MOTOR_1 + MOTOR_COUNT and not motors_off[function - MOTOR_1]:
            fraction = _clamp(command.rotor_speed_radps[function - MOTOR_1] / self._w_max_radps, 0.0, 1.0)
            return low + fraction * (high - low)
        if SERVO_1 <= function < SERVO_1 + SERVO_COUNT:
            stroke = self._stroke_m
            value = command.arm_displacement_m[function - SERVO_1] / stroke if stroke > 0.0 else 0.0
            return low + (_clamp(value, -1.0, 1.0) + 1.0) / 2.0 * (high - low)
        if ACTUATOR_SET_1 <= function < ACTUATOR_SET_1 + ACTUATOR_SET_COUNT:
            value = self._actuator_set[function - ACTUATOR_SET_1]
            if math.isfinite(value):
                return low + (_clamp(value, -1.0, 1.0) + 1.0) / 2.0 * (high - low)
        return float(self._disarmed_us[n])
