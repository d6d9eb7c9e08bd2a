"""Offboard (PX4): fly the targets a companion computer or ground station streams.

PX4's rules: targets are taken whatever the mode (so a stream can run before the switch); the
mode can be entered, and the vehicle armed in it, only while the stream is alive: the last target
younger than COM_OF_LOSS_T. When the stream stops in Offboard the failsafe flies COM_OBL_RC_ACT
(slidequad_fc.failsafe) until it comes back. What each target means is `targets.TargetFlyer`'s.
The sliding-arm control mode (SQ_CTRL_MODE) applies under every kind of target: the cascade below
is the same.
"""

from __future__ import annotations

from slidequad_fc.messages import VehicleState
from slidequad_fc.manual_input import RcLossException
from slidequad_fc.modes.base import FlightMode, ModeSetpoint
from slidequad_fc.modes.nav_state import NavState
from slidequad_fc.modes.targets import TargetFlyer
from slidequad_fc.params import ParamDef
from slidequad_fc.setpoints import AttitudeTarget, PositionTarget

PARAMS = (
    ParamDef("COM_OF_LOSS_T", 1.0, 0.0, 60.0, "s", "Offboard signal lost after this long without a target"),
)

NO_OFFBOARD_SIGNAL = "no offboard signal"


class Offboard(FlightMode):
    rc_loss_exception = RcLossException.OFFBOARD
    state = NavState.OFFBOARD
    needs_offboard_signal = True

    def __init__(self, nav, flyer: TargetFlyer):
        super().__init__(nav)
        self.flyer = flyer
        self._last_target_us: int | None = None
        self._loss_us = 1_000_000

    def set_params(self, v: dict[str, float]) -> None:
        self.flyer.set_params(v)
        self._loss_us = int(round(v["COM_OF_LOSS_T"] * 1e6))

    def take(self, now_us: int, target: PositionTarget | AttitudeTarget, active: bool) -> None:
        """A target arrived (any mode: PX4 keeps the latest for the switch to Offboard)."""
        self._last_target_us = now_us
        self.flyer.set_target(target, self.nav.state if active else None)

    def signal_ok(self, now_us: int) -> bool:
        return self._last_target_us is not None and now_us - self._last_target_us < self._loss_us

    def refusal(self, now_us: int) -> str:
        return "" if self.signal_ok(now_us) else NO_OFFBOARD_SIGNAL

    def arming_refusal(self, now_us: int) -> str:
        return "" if self.signal_ok(now_us) else "Arming denied: offboard signal lost"

    def activate(self, now_us: int) -> None:
        if self.nav.state is not None:
            self.flyer.start(self.nav.state)

    def on_arming(self, now_us: int) -> NavState | None:
        self.activate(now_us)
        return None

    def wants_flight(self) -> bool:
        state = self.nav.state
        return state is not None and self.flyer.asks_to_climb(state)

    def setpoint(self, now_us: int, state: VehicleState) -> ModeSetpoint:
        return self.flyer.fly(self.nav, now_us, state, self.wants_flight())
