"""Closed-loop sign and robustness checks: the cascade flying the plant through the runtime.

Each flight runs the firmware in lockstep with the controller fed ground truth (SIM_TRUTH_EST=1),
and starts in hover at 1 m altitude (NED down = -1) with the rotors at hover speed. A 1 kHz probe
task lets a test look at every plant step. Flights are kept to a few simulated seconds.
"""

import math

import pytest

from firmware_sim.runtime.scheduler import Task
from firmware_sim.sitl import Sitl, SitlConfig
from slidequad_fc.messages import TrajectorySetpoint

START = (0.0, 0.0, -1.0)
MODES = {0: "conventional", 1: "arm_only", 2: "combined"}
DIRECTIONS = {"+x": (0.5, 0.0, -1.0), "-x": (-0.5, 0.0, -1.0), "+y": (0.0, 0.5, -1.0), "-y": (0.0, -0.5, -1.0)}


class Flight:
    """An armed vehicle in hover, steered to `target`; `time_us` counts from arming."""

    def __init__(self, mode, **overrides):
        self.sitl = Sitl(SitlConfig(timing="lockstep", params={"SQ_CTRL_MODE": mode, "SIM_TRUTH_EST": 1.0,
                                                           **overrides}))
        self.plant, self.store = self.sitl.plant, self.sitl.store
        self.cascade = self.sitl.firmware.cascade
        self.each_step = None
        self.sitl.add_task(Task("probe", self._probe, 1000, 1000, 90))
        self.plant.reset(START, rotor_speed_radps=(self.plant.hover_speed_radps(),) * 4)
        self.target = START
        self.sitl.firmware.setpoint_source = lambda now_us, state: TrajectorySetpoint(now_us, self.target)
        self.sitl.run_for(0.004)  # arm on an attitude-loop tick, so the first command is a flying one
        self.t0_us = self.sitl.now_us()
        assert self.sitl.firmware.arm(self.t0_us, force=True).accepted  # in the air, before the EKF aligns

    @property
    def time_us(self):
        return self.sitl.now_us() - self.t0_us

    def _probe(self, now_us):
        if self.each_step is not None:
            self.each_step(self)

    def close(self):
        self.sitl.close()


@pytest.fixture
def flights():
    made = []

    def make(mode, **overrides):
        flight = Flight(mode, **overrides)
        made.append(flight)
        return flight, flight.store
    yield make
    for flight in made:
        flight.close()


def fly(flight, target, seconds, each_step=None):
    flight.target, flight.each_step = target, each_step
    flight.sitl.run_for(seconds)
    return flight.plant.vehicle_state()


@pytest.mark.parametrize("direction", list(DIRECTIONS))
@pytest.mark.parametrize("mode", list(MODES), ids=list(MODES.values()))
def test_vehicle_moves_toward_setpoint(flights, mode, direction):
    # GIVEN a hovering vehicle in the given control mode
    flight, _ = flights(mode)
    target = DIRECTIONS[direction]
    axis = 0 if "x" in direction else 1
    other = 1 - axis
    sign = 1.0 if direction[0] == "+" else -1.0
    # WHEN it is commanded 0.5 m along one horizontal axis for 1.5 s
    final = fly(flight, target, 1.5)
    # THEN it has moved toward the setpoint as far as measured, and not sideways (measured, the same
    #      in all four directions: 0.367 m conventional, 0.408 m arm-only, 0.369 m combined, bounds
    #      0.30-0.48 m; sideways under 4e-6 m, bound 1 mm; altitude 6.2-7.1 mm off, bound 12 mm)
    moved = final.position_ned_m[axis] - START[axis]
    assert 0.30 < sign * moved < 0.48, f"moved {moved:+.3f} m along axis {axis}"
    assert abs(final.position_ned_m[other] - START[other]) < 1e-3
    assert abs(final.position_ned_m[2] - START[2]) < 0.012


@pytest.mark.parametrize("direction", ["+x", "-y"])
def test_arm_only_uses_arms_and_never_rotor_roll_pitch(flights, direction):
    # GIVEN a hovering vehicle in arm_only mode
    flight, _ = flights(1)
    deltas_nonzero = []
    max_arm = [0.0]

    def check(f):
        d = f.cascade.command.rotor_delta_radps
        if d[0] != 0.0 or d[1] != 0.0:
            deltas_nonzero.append((f.time_us, d))
        arm = f.plant.arm_state().displacement_m
        max_arm[0] = max(max_arm[0], abs(arm[0]), abs(arm[1]))

    # WHEN it flies toward a horizontal setpoint for 1.5 s, sampled every step
    fly(flight, DIRECTIONS[direction], 1.5, check)
    # THEN the rotor roll/pitch deltas were exactly 0.0 at every step and the arms really moved
    #      (measured 9.7 mm either way; bound 5 mm)
    assert deltas_nonzero == []
    assert max_arm[0] > 0.005


def test_conventional_keeps_arms_exactly_centred(flights):
    # GIVEN a hovering vehicle in conventional mode
    flight, _ = flights(0)
    seen = []

    def check(f):
        arm = f.plant.arm_state()
        cmd = f.cascade.command.arm_displacement_m
        if arm.displacement_m != (0.0, 0.0) or cmd != (0.0, 0.0):
            seen.append((f.time_us, arm.displacement_m, cmd))

    # WHEN it flies a diagonal step for 1.5 s
    final = fly(flight, (0.5, -0.5, -1.0), 1.5, check)
    # THEN the arms (commanded and measured) stayed at exactly 0.0 while the vehicle moved
    assert seen == []
    assert final.position_ned_m[0] > 0.1 and final.position_ned_m[1] < -0.1


def test_mode_switch_conventional_to_arm_only_in_flight(flights):
    # GIVEN a vehicle flying in conventional mode toward a setpoint 1 m north
    flight, store = flights(0)
    target = (1.0, 0.0, -1.0)
    max_tilt = [0.0]
    reached_at = [None]
    deltas_after_switch = []

    def watch(f):
        s = f.plant.vehicle_state()
        max_tilt[0] = max(max_tilt[0], abs(s.roll_rad), abs(s.pitch_rad))
        if reached_at[0] is None and math.dist(s.position_ned_m, target) < 0.1:
            reached_at[0] = f.time_us * 1e-6

    fly(flight, target, 1.0, watch)
    assert flight.plant.arm_state().displacement_m == (0.0, 0.0)
    # WHEN after 1 s the control mode parameter is set to arm_only (the commander applies parameter
    #      changes at 20 Hz, so the switch lands within 50 ms)
    store.set("SQ_CTRL_MODE", 1)

    def watch_after(f):
        watch(f)
        d = f.cascade.command.rotor_delta_radps
        if f.time_us >= 1_050_000 and (d[0] != 0.0 or d[1] != 0.0):
            deltas_after_switch.append(d)

    fly(flight, target, 7.0, watch_after)
    # THEN it kept flying upright, with rotor roll/pitch deltas off, and reached the setpoint within
    #      0.1 m (measured: 10.3 deg of tilt at most, bound 15 deg; reached at 2.19 s, bound 3 s; 0.017 m
    #      off at 8 s, bound 0.05 m)
    assert math.degrees(max_tilt[0]) < 15.0
    assert deltas_after_switch == []
    assert reached_at[0] is not None and reached_at[0] <= 3.0
    assert math.dist(flight.plant.vehicle_state().position_ned_m, target) < 0.05


@pytest.mark.parametrize("mode", list(MODES), ids=list(MODES.values()))
def test_saturation_robustness_with_low_rotor_ceiling(flights, mode):
    # GIVEN CA_W_MAX lowered to 150 rad/s (hover is about 132 rad/s: little headroom)
    flight, store = flights(mode, CA_W_MAX=150.0)
    w_min, w_max = store.get("CA_W_MIN"), store.get("CA_W_MAX")
    target = (3.0, 0.0, -1.0)
    max_tilt = [0.0]
    reached_at = [None]
    out_of_range = []

    def watch(f):
        s = f.plant.vehicle_state()
        max_tilt[0] = max(max_tilt[0], abs(s.roll_rad), abs(s.pitch_rad))
        if reached_at[0] is None and math.dist(s.position_ned_m, target) < 0.2:
            reached_at[0] = f.time_us * 1e-6
        if any(not (w_min <= w <= w_max) for w in f.cascade.command.rotor_speed_radps):
            out_of_range.append(f.cascade.command.rotor_speed_radps)

    # WHEN it is given a 3 m step and flies for up to 12 s
    fly(flight, target, 12.0, watch)
    # THEN it stays upright, never commands a rotor outside the limits, and gets within 0.2 m
    #      (measured: 27.8-35.4 deg of tilt at most, bound 42 deg; reached at 2.33-2.45 s, bound 3.5 s)
    assert math.degrees(max_tilt[0]) < 42.0
    assert out_of_range == []
    assert reached_at[0] is not None and reached_at[0] <= 3.5
