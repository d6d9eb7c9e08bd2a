"""The output driver against PX4's output functions and pulse scaling (PWM_MAIN_FUNC/DIS/MIN/MAX)."""

from __future__ import annotations

import math

import pytest

from firmware_sim.emulator_params import default_store
from firmware_sim.runtime.outputs import OutputDriver
from slidequad_fc.messages import ActuatorCommand

NAN = math.nan
W_MAX = 264.0    # CA_W_MAX's default [rad/s]
STROKE = 0.06    # CA_ARM_STROKE's default [m]
COMMAND = ActuatorCommand(0, (66.0, 132.0, 198.0, 264.0), (0.03, -0.06), (0.0, 0.0, 0.0))
RUNNING = (False,) * 4


def driver(**overrides) -> OutputDriver:
    values = default_store().values()
    values.update(overrides)
    return OutputDriver(values)


def test_out_of_the_box_the_outputs_are_the_four_motors_then_the_two_arm_servos():
    outputs = driver()
    assert outputs.functions == (101, 102, 103, 104, 201, 202)
    # every actuator has its output: the command reaches the actuators as the flight code gave it
    assert outputs.drive(COMMAND) == COMMAND
    # armed: a motor between MIN and MAX in proportion to its speed, a servo about 1500 over the stroke
    assert outputs.pulse_widths_us(COMMAND, True, RUNNING) == pytest.approx(
        (1000 + 66 / W_MAX * 1000, 1500.0, 1000 + 198 / W_MAX * 1000, 2000.0, 1750.0, 1000.0))
    # disarmed: the disarmed values, motors at 900 (stopped), servos at their centre
    assert outputs.pulse_widths_us(COMMAND, False, RUNNING) == (900.0,) * 4 + (1500.0,) * 2


def test_a_motor_stopped_by_an_injected_failure_shows_its_disarmed_value():
    pulses = driver().pulse_widths_us(COMMAND, True, (False, True, False, False))
    assert pulses[1] == 900.0 and pulses[0] > 1000.0


def test_actuator_set_outputs_show_each_value_over_min_max_and_nan_leaves_a_value_as_it_was():
    # GIVEN outputs 5 and 6 as "Peripheral via Actuator Set 5 and 6", output 5's range 1100-1900
    outputs = driver(PWM_MAIN_FUNC5=305, PWM_MAIN_FUNC6=306, PWM_MAIN_MIN5=1100, PWM_MAIN_MAX5=1900)
    # THEN never set, they show their disarmed values (those of the servo outputs they were), armed too
    assert outputs.pulse_widths_us(COMMAND, True, RUNNING)[4:] == (1500.0, 1500.0)
    # WHEN actuator 5 is set to 0.5 (6 unset)
    outputs.set_actuators((NAN, NAN, NAN, NAN, 0.5, NAN))
    assert outputs.pulse_widths_us(COMMAND, True, RUNNING)[4:] == (1100 + 0.75 * 800, 1500.0)
    # WHEN then only actuator 6 is set (beyond the range: clamped to 1): actuator 5 keeps its value
    outputs.set_actuators((NAN, NAN, NAN, NAN, NAN, 3.0))
    assert outputs.actuator_set[4:] == (0.5, 3.0)
    assert outputs.pulse_widths_us(COMMAND, True, RUNNING)[4:] == (1700.0, 2000.0)
    # AND disarmed, every output is at its disarmed value
    assert outputs.pulse_widths_us(COMMAND, False, RUNNING)[4:] == (1500.0, 1500.0)


def test_an_actuator_no_output_drives_gets_no_command_a_rotor_stops_and_an_arm_holds_its_centre():
    # GIVEN rotor 1's output disabled and arm X's output given to an actuator set
    outputs = driver(PWM_MAIN_FUNC1=0, PWM_MAIN_FUNC5=301)
    driven = outputs.drive(COMMAND)
    assert driven.rotor_speed_radps == (0.0, 132.0, 198.0, 264.0)
    assert driven.arm_displacement_m == (0.0, -0.06)
    # AND the disabled output shows its disarmed value even armed
    assert outputs.pulse_widths_us(COMMAND, True, RUNNING)[0] == 900.0


def test_a_function_may_move_to_another_output_and_one_the_airframe_lacks_drives_nothing():
    # GIVEN motor 1 on output 5 (arm X's output), output 1 on motor 5 (none on this airframe)
    outputs = driver(PWM_MAIN_FUNC1=105, PWM_MAIN_FUNC5=101)
    driven = outputs.drive(COMMAND)
    assert driven.rotor_speed_radps == COMMAND.rotor_speed_radps and driven.arm_displacement_m == (0.0, -0.06)
    pulses = outputs.pulse_widths_us(COMMAND, True, RUNNING)
    assert pulses[0] == 900.0 and pulses[4] == pytest.approx(1000 + 66 / W_MAX * 1000)


def test_parameters_change_the_mapping_live():
    outputs = driver()
    values = default_store().values()
    values["PWM_MAIN_FUNC2"] = 0
    outputs.set_params(values)
    assert outputs.drive(COMMAND).rotor_speed_radps[1] == 0.0
