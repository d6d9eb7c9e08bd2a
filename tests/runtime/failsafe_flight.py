"""A lockstep flight without a link for the failsafe tests: the commander's events and the HEARTBEAT
system status as the link would send them."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.profiles import PROFILES
from firmware_sim.mavlink.telemetry import TelemetryBuilder
from firmware_sim.runtime.pacing import LOCKSTEP
from firmware_sim.sitl import Sitl, SitlConfig
from slidequad_fc.modes import NavState
from slidequad_fc.events import Disarmed, Landed, StatusText
from slidequad_fc.geodesy import LocalProjection


STEP_S = 0.2
FAST_RETURN = {"RTL_RETURN_ALT": 3.0}  # a short return: the flights stay short


class Flight:
    """A lockstep vehicle, taken off to MIS_TAKEOFF_ALT, that records its events and the modes it
    flew after the takeoff."""

    def __init__(self, seed: int = 2, **params):
        self.sitl = Sitl(SitlConfig(timing=LOCKSTEP, seed=seed, params=params))
        self.firmware = self.sitl.firmware
        self.commander = self.firmware.commander
        self.telemetry = TelemetryBuilder(self.firmware, None, PROFILES["px4"], LocalProjection(self.firmware.origin))
        self.events: list = []
        self.firmware.event_listeners.append(self.events.append)
        self.modes: list[NavState] = []  # each mode flown, in order
        self.critical_heartbeat = False  # a HEARTBEAT said MAV_STATE_CRITICAL at some step

    def take_off(self) -> None:
        self.sitl.run_for(3.0)  # the estimate converges, home is taken
        now_us = self.sitl.now_us()
        assert self.commander.takeoff(now_us).accepted
        assert self.firmware.arm(now_us).accepted
        assert self.run_until(lambda: self.commander.nav_state is NavState.HOLD, 15.0)
        self.modes.clear()

    def run_until(self, done, limit_s: float) -> bool:
        for _ in range(round(limit_s / STEP_S)):
            self.sitl.run_for(STEP_S)
            mode = self.commander.nav_state
            if not self.modes or self.modes[-1] is not mode:
                self.modes.append(mode)
            beat = self.telemetry.heartbeat(self.sitl.now_us())
            self.critical_heartbeat |= beat.system_status == mavlink.MAV_STATE_CRITICAL
            if done():
                return True
        return False

    def run_until_disarmed(self, limit_s: float) -> bool:
        """Disarmed within `limit_s`, and the commander's events of it told (at its next cycle: a
        disarming late in a step is not in `events` at the step's end)."""
        disarmed = self.run_until(lambda: not self.commander.armed, limit_s)
        self.sitl.run_for(0.1)
        return disarmed

    def texts(self) -> list[str]:
        return [e.text for e in self.events if isinstance(e, StatusText)]

    def ended_landed_and_disarmed(self) -> bool:
        kinds = [type(e) for e in self.events]
        return not self.commander.armed and self.commander.landed and Landed in kinds and Disarmed in kinds

    def close(self) -> None:
        self.sitl.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
