"""A vehicle whose simulated time moves only when told: run for T, run until a condition, pause.

    with SteppedVehicle(Sitl(SitlConfig(timing=STEPPED, link=LinkConfig(...)))) as vehicle:
        vehicle.run_until("armed", timeout_s=30)   # while a GCS arms it over MAVLink
        vehicle.run_for(5.0)

Between two steps the vehicle is paused: simulated time holds, nothing is streamed, and `pause()`
answers what its ground stations have sent (a parameter read, a mission transfer's next item, a
command's ACK) at the paused time. Every step begins with a pause, so a message sent before a step
is handled at the step's first instant, before any task runs (docs/timing.md, "Stepped").

Simulated time moves in the plant's steps (1 ms): a step asked to end between two ends on the next.
`run_until` checks its condition every CHECK_PERIOD_US of simulated time (the firmware's fastest
rate, after the MAVLink tasks of that tick), and before the first tick, so it stops at the first
such instant at which the condition holds: the same instant on every run.
"""

from __future__ import annotations

import math
from typing import Callable

from firmware_sim.runtime.pacing import STEPPED
from firmware_sim.sitl import Sitl
from firmware_sim.stepping import conditions
from slidequad_fc.events import MissionItemReached

CHECK_PERIOD_US = 4_000  # the IMU, control and MAVLink rate (250 Hz)
US_PER_S = 1_000_000


def duration_us(seconds: float) -> int:
    """Whole microseconds of `seconds`; ValueError for a negative or non-finite one."""
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not math.isfinite(seconds) \
            or seconds < 0:
        raise ValueError(f"a duration is 0 or more finite seconds, not {seconds!r}")
    return int(round(seconds * US_PER_S))


class SteppedVehicle:
    """Drives `sitl` (built with timing STEPPED, not yet run), which it starts: simulated time 0, paused.
    Tasks of its own (`Sitl.add_task`) are added before."""

    def __init__(self, sitl: Sitl):
        if sitl.config.timing != STEPPED:
            raise ValueError(f"a stepped vehicle needs timing={STEPPED!r}, not {sitl.config.timing!r}")
        self.sitl = sitl
        self.items_reached: list[int] = []  # MISSION_ITEM_REACHED seqs, in order (item_reached=N)
        sitl.firmware.event_listeners.append(self._note_event)
        sitl.start()

    def _note_event(self, event) -> None:
        if isinstance(event, MissionItemReached):
            self.items_reached.append(event.seq)

    @property
    def time_us(self) -> int:
        return self.sitl.now_us()

    @property
    def stopped(self) -> bool:
        """Asked to stop (`Sitl.stop`: a signal, a task): no step runs any more."""
        return self.sitl.stop_requested

    def pause(self) -> int:
        """Answer what has arrived on the link, at the paused time; simulated time does not move."""
        if self.sitl.mavlink is not None:
            self.sitl.mavlink.serve_pending(self.time_us)
        return self.time_us

    def run_for(self, seconds: float) -> int:
        """Serve the link, then run `seconds` of simulated time (whole microseconds); the new time."""
        end_us = self.time_us + duration_us(seconds)
        self.pause()
        self.sitl.run_until(end_us)
        return self.time_us

    def run_until(self, condition: str | Callable[["SteppedVehicle"], bool], timeout_s: float) -> bool:
        """Serve the link, then run until `condition` (a name of `conditions`, or a predicate of this
        vehicle) holds, checked every CHECK_PERIOD_US, or `timeout_s` of simulated time have passed.
        Whether it holds."""
        holds = conditions.parse(condition) if isinstance(condition, str) else condition
        end_us = self.time_us + duration_us(timeout_s)
        self.pause()
        while not holds(self):
            now_us = self.time_us
            if now_us >= end_us or self.stopped:
                return False
            self.sitl.run_until(min(end_us, now_us - now_us % CHECK_PERIOD_US + CHECK_PERIOD_US))
        return True

    def state(self) -> dict:
        """What a test asks between steps: time, arming, mode, landed, height above home, items reached."""
        firmware = self.sitl.firmware
        altitude = conditions.altitude_m(self)
        return {"time_us": self.time_us, "armed": firmware.armed, "mode": firmware.commander.nav_state.name,
                "landed": firmware.commander.landed,
                "altitude_m": round(altitude, 3) if math.isfinite(altitude) else None,
                "items_reached": list(self.items_reached)}

    def close(self) -> None:
        self.sitl.close()

    def __enter__(self) -> "SteppedVehicle":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
