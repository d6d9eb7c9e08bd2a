"""ArduCopter's pilot modes on the sticks (RC_CHANNELS_OVERRIDE or MANUAL_CONTROL as RC):
Stabilize and AltHold here; Loiter and PosHold are holds that take the sticks (hold.py).

ArduCopter's own curves (slidequad_fc.stick_shaping, ac_*): lean angles up to ANGLE_MAX, the yaw
rate PILOT_Y_RATE, the climb rate PILOT_SPEED_UP / _DN outside THR_DZ of mid stick, and in
Stabilize the throttle as the collective with MOT_THST_HOVER at mid stick.
- Stabilize (0): lean angles, yaw rate and throttle, past the position loop.
- AltHold (2): lean angles flown as their horizontal acceleration, the climb rate, the altitude
  locked where the throttle returns to the dead band.
"""

from __future__ import annotations

from slidequad_fc.messages import AttitudeSetpoint, TrajectorySetpoint, VehicleState
from slidequad_fc.modes.manual import Stabilized, _PilotMode, attitude_setpoint
from slidequad_fc.modes.nav_state import NavState
from slidequad_fc.modes.targets import tilt_acceleration_ned
from slidequad_fc.setpoints import ManualInput
from slidequad_fc.stick_shaping import ac_climb_rate, ac_pilot_throttle, ac_stick_lean_angles, ac_yaw_rate


class _ArduCopterPilot(_PilotMode):
    def wants_flight(self) -> bool:
        return ac_climb_rate(self._sticks(), self._params) > 0.0

    def _yaw_rate_radps(self, sticks: ManualInput) -> float:
        return ac_yaw_rate(sticks, self._params)

    def _down_speed_mps(self, sticks: ManualInput) -> float:
        return -ac_climb_rate(sticks, self._params)


class AcStabilize(_ArduCopterPilot):
    state = NavState.STABILIZE
    needs_position = False

    def wants_flight(self) -> bool:
        return Stabilized.wants_flight(self)

    def _fly(self, now_us: int, state: VehicleState, dt_s: float) -> AttitudeSetpoint:
        sticks = self._sticks()
        roll, pitch = ac_stick_lean_angles(sticks, self._params)
        return attitude_setpoint(now_us, roll, pitch, self._yaw_rad, ac_pilot_throttle(sticks, self._params),
                                 self._params)


class AcAltHold(_ArduCopterPilot):
    state = NavState.ALT_HOLD
    needs_position = False

    def _fly(self, now_us: int, state: VehicleState, dt_s: float) -> TrajectorySetpoint:
        roll, pitch = ac_stick_lean_angles(self._sticks(), self._params)
        a_n, a_e, _ = tilt_acceleration_ned(roll, pitch, self._yaw_rad)
        down, v_d = self._vertical(state)
        p, v = state.position_ned_m, state.velocity_ned_mps
        return TrajectorySetpoint(now_us, (p[0], p[1], down), (v[0], v[1], v_d), (a_n, a_e, 0.0), self._yaw_rad)
