"""ArduCopter's Guided: a hold that also flies the targets a ground station or companion sends.

ArduCopter shows its hold as GUIDED, so on that profile the hold is this mode. A position target
is flown until another comes; a velocity, acceleration or attitude target is a stream, and one
older than GUID_TIMEOUT stops the vehicle where it is (ArduCopter's guided timeout), as does
entering the mode again or a reposition (DO_REPOSITION flies the follower's leg, as in Hold).
"""

from __future__ import annotations

from slidequad_fc.messages import VehicleState
from slidequad_fc.modes.base import ModeSetpoint
from slidequad_fc.modes.hold import Hold
from slidequad_fc.modes.targets import TargetFlyer
from slidequad_fc.navigation import Vector
from slidequad_fc.params import ParamDef
from slidequad_fc.setpoints import AttitudeTarget, PositionTarget

PARAMS = (
    ParamDef("GUID_TIMEOUT", 3.0, 0.1, 5.0, "s",
             "Guided: a velocity, acceleration or attitude target older than this stops the vehicle"),
)


class Guided(Hold):
    def __init__(self, nav, flyer: TargetFlyer):
        super().__init__(nav)
        self.flyer = flyer
        self._target_us = 0
        self._timeout_us = 3_000_000

    def set_params(self, v: dict[str, float]) -> None:
        self.flyer.set_params(v)
        self._timeout_us = int(round(v["GUID_TIMEOUT"] * 1e6))

    def activate(self, now_us: int) -> None:
        self.flyer.target = None
        super().activate(now_us)

    def deactivate(self) -> None:
        self.flyer.target = None

    def reposition(self, target_ned_m: Vector | None, yaw_rad: float) -> None:
        self.flyer.target = None
        super().reposition(target_ned_m, yaw_rad)

    def take(self, now_us: int, target: PositionTarget | AttitudeTarget) -> None:
        self._target_us = now_us
        self.flyer.set_target(target, self.nav.state)

    def wants_flight(self) -> bool:
        state = self.nav.state
        return self.flyer.target is not None and state is not None and self.flyer.asks_to_climb(state)

    def setpoint(self, now_us: int, state: VehicleState) -> ModeSetpoint:
        target = self.flyer.target
        if target is None:
            return super().setpoint(now_us, state)
        streamed = isinstance(target, AttitudeTarget) or not target.controls_position
        if streamed and now_us - self._target_us > self._timeout_us:  # the stream stopped: stop here
            self.flyer.target = None
            self.nav.follower.reset(state.position_ned_m, state.yaw_rad)
            self.nav.follower.brake()
            return super().setpoint(now_us, state)
        return self.flyer.fly(self.nav, now_us, state, self.wants_flight())
