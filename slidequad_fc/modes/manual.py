"""PX4's pilot modes: Position, Altitude, Stabilized and Acro, flown on the sticks (MANUAL_CONTROL or RC).

What the sticks mean is `slidequad_fc.stick_shaping` (PX4's curves and parameters); here each
mode turns them into what the position loop or the attitude loop flies:
- Position (POSCTL): horizontal velocity from PX4's acceleration-based sticks, locked to a
  position once the sticks are centred and the vehicle has stopped; vertical speed from the
  throttle (mid stick holds the altitude, locked where it stops); yaw rate from the yaw stick.
- Altitude (ALTCTL): the horizontal sticks tilt the vehicle (MPC_MAN_TILT_MAX), flown as the
  horizontal acceleration of that tilt; vertical and yaw as in Position.
- Stabilized: roll and pitch from the sticks, yaw rate, and the collective straight from the
  throttle (MPC_THR_HOVER at mid stick), past the position loop.
- Acro: body rates from the sticks (MC_ACRO_*), integrated onto the attitude setpoint (the
  attitude loop tracks the rates), and the throttle as the collective.
Without sticks (none yet, or lost) the sticks read centred, the throttle at mid stick: the
vehicle holds (Position, Altitude) or levels (Stabilized) while the failsafe decides. Entering
one needs sticks (PX4: "No manual control input").
"""

from __future__ import annotations

import math

from slidequad_fc.frames import euler_from_quat, wrap_pi
from slidequad_fc.land_detector import FlightPhase
from slidequad_fc.messages import AttitudeSetpoint, TrajectorySetpoint, VehicleState
from slidequad_fc.modes.base import FlightMode, ModeSetpoint
from slidequad_fc.modes.nav_state import NavState
from slidequad_fc.setpoints import ManualInput
from slidequad_fc.stick_shaping import (StickAccelerationXY, acro, altctl_acceleration_ne, stabilized, stick_params,
                                        vertical_velocity_demand, yaw_rate_demand)

NO_MANUAL_INPUT = "no manual control input"
_CENTRED = ManualInput(0, 0.0, 0.0, 0.0, 0.5)


class _PilotMode(FlightMode):
    """What the three share: the sticks, the held yaw and altitude, and resting on the ground."""

    needs_manual_input = True

    def __init__(self, nav):
        super().__init__(nav)
        self._params: dict[str, float] = {}
        self._yaw_rad = 0.0
        self._locked_down_m: float | None = None
        self._last_us: int | None = None

    def set_params(self, v: dict[str, float]) -> None:
        self._params = stick_params(v, "CA_KF", "CA_W_MAX")  # the sticks', and the collective's scale

    def refusal(self, now_us: int) -> str:
        return "" if self.nav.sticks_present else NO_MANUAL_INPUT

    def arming_refusal(self, now_us: int) -> str:
        return "" if self.nav.sticks_present else "Arming denied: no manual control input"

    def activate(self, now_us: int) -> None:
        state = self.nav.state
        if state is not None:
            self._start(state)
        self._last_us = None

    def on_arming(self, now_us: int) -> NavState | None:
        self.activate(now_us)
        return None

    def _start(self, state: VehicleState) -> None:
        self._yaw_rad = state.yaw_rad
        self._locked_down_m = state.position_ned_m[2]

    def _sticks(self) -> ManualInput:
        return self.nav.sticks or _CENTRED

    def wants_flight(self) -> bool:
        return self._sticks().throttle > 0.5 + self._params["MPC_HOLD_DZ"] / 2.0

    def flight_phase(self) -> FlightPhase:
        return FlightPhase.CRUISE

    def _yaw_rate_radps(self, sticks: ManualInput) -> float:
        """The yaw stick's rate (PX4's curve; ArduCopter's modes have their own)."""
        return yaw_rate_demand(sticks, self._params)

    def _down_speed_mps(self, sticks: ManualInput) -> float:
        """The throttle's vertical speed, down positive, 0 inside the dead band."""
        return vertical_velocity_demand(sticks, self._params)

    def _step(self, now_us: int) -> float:
        dt_s = 0.0 if self._last_us is None else max(0.0, (now_us - self._last_us) * 1e-6)
        self._last_us = now_us
        self._yaw_rad = wrap_pi(self._yaw_rad + self._yaw_rate_radps(self._sticks()) * dt_s)
        return dt_s

    def _vertical(self, state: VehicleState) -> tuple[float, float]:
        """(down position, down velocity) of the throttle: mid stick locks the altitude."""
        speed = self._down_speed_mps(self._sticks())
        if speed != 0.0:
            self._locked_down_m = None
            return state.position_ned_m[2], speed
        if self._locked_down_m is None:
            self._locked_down_m = state.position_ned_m[2]
        return self._locked_down_m, 0.0

    def setpoint(self, now_us: int, state: VehicleState) -> ModeSetpoint:
        if self.nav.landed and not self.wants_flight():
            self._start(state)
            self._last_us = now_us
            return self.nav.follower.rest_on_ground(now_us, state)
        self.nav.follower.reset(state.position_ned_m, state.yaw_rad)  # a later mode starts from here
        setpoint = self._fly(now_us, state, self._step(now_us))
        if self.nav.pressing_on_ground(now_us, state, setpoint):
            self._start(state)
            return self.nav.follower.rest_on_ground(now_us, state)
        return setpoint

    def _fly(self, now_us: int, state: VehicleState, dt_s: float) -> ModeSetpoint:
        raise NotImplementedError


class Position(_PilotMode):
    state = NavState.POSCTL

    def __init__(self, nav):
        super().__init__(nav)
        self._sticks_xy: StickAccelerationXY | None = None
        self._locked_ne_m: tuple[float, float] | None = None

    def set_params(self, v: dict[str, float]) -> None:
        super().set_params(v)
        if self._sticks_xy is None:
            self._sticks_xy = StickAccelerationXY(v)
        else:
            self._sticks_xy.set_params(v)

    def _start(self, state: VehicleState) -> None:
        super()._start(state)
        self._sticks_xy.reset(state.velocity_ned_mps[:2], (0.0, 0.0))
        self._locked_ne_m = None

    def _fly(self, now_us: int, state: VehicleState, dt_s: float) -> TrajectorySetpoint:
        sticks_xy = self._sticks_xy
        v_n, v_e = sticks_xy.update(self._sticks(), self._yaw_rad, dt_s)
        a_n, a_e = sticks_xy.acceleration_ne_mps2
        if sticks_xy.holding:
            if self._locked_ne_m is None:
                self._locked_ne_m = state.position_ned_m[:2]
            north, east = self._locked_ne_m
        else:
            self._locked_ne_m = None
            north, east = state.position_ned_m[:2]
        down, v_d = self._vertical(state)
        return TrajectorySetpoint(now_us, (north, east, down), (v_n, v_e, v_d), (a_n, a_e, 0.0), self._yaw_rad)


class Altitude(_PilotMode):
    state = NavState.ALTCTL

    def _fly(self, now_us: int, state: VehicleState, dt_s: float) -> TrajectorySetpoint:
        a_n, a_e = altctl_acceleration_ne(self._sticks(), self._yaw_rad, self._params)
        down, v_d = self._vertical(state)
        p, v = state.position_ned_m, state.velocity_ned_mps
        return TrajectorySetpoint(now_us, (p[0], p[1], down), (v[0], v[1], v_d), (a_n, a_e, 0.0), self._yaw_rad)


class Stabilized(_PilotMode):
    state = NavState.STABILIZED
    needs_position = False  # attitude and throttle only

    def wants_flight(self) -> bool:
        return self._sticks().throttle > 0.05

    def _fly(self, now_us: int, state: VehicleState, dt_s: float) -> AttitudeSetpoint:
        demand = stabilized(self._sticks(), self._yaw_rad, self._params)
        roll, pitch, yaw = euler_from_quat(*demand.attitude_wxyz)
        return attitude_setpoint(now_us, roll, pitch, yaw, demand.thrust, self._params)


class Acro(Stabilized):
    state = NavState.ACRO

    def _start(self, state: VehicleState) -> None:
        super()._start(state)
        self._attitude = (state.roll_rad, state.pitch_rad, state.yaw_rad)

    def _fly(self, now_us: int, state: VehicleState, dt_s: float) -> AttitudeSetpoint:
        demand = acro(self._sticks(), self._params)
        p, q, r = demand.body_rates_frd_radps
        roll, pitch, yaw = self._attitude
        self._attitude = roll, pitch, yaw = (wrap_pi(roll + p * dt_s), max(-1.5, min(1.5, pitch + q * dt_s)),
                                             wrap_pi(yaw + r * dt_s))
        return attitude_setpoint(now_us, roll, pitch, yaw, demand.thrust, self._params)


def attitude_setpoint(now_us: int, roll_rad: float, pitch_rad: float, yaw_rad: float, thrust: float,
                      p: dict[str, float]) -> AttitudeSetpoint:
    """An attitude with a collective given as a fraction of the rotors' full thrust."""
    kf = p["CA_KF"]
    thrust_n = thrust * 4.0 * kf * p["CA_W_MAX"] ** 2
    return AttitudeSetpoint(now_us, roll_rad, pitch_rad, yaw_rad, thrust_n, math.sqrt(thrust_n / (4.0 * kf)))
