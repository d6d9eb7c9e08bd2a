"""The clock a ground station's waits count on, and the vehicle's time as its messages tell it.

`now_s(master)` is what every wait in gcs_scripts measures its timeout on: the wall clock
(time.monotonic) on an ordinary connection, the vehicle's simulated time on a stepped one
(stepped_link.SteppedConnection), so that a test that waits "5 s" waits 5 simulated seconds there,
however fast or slow the machine runs the vehicle.

`VehicleTime` tells the vehicle's simulated time from what it sends: SYSTEM_TIME and every message
with a `time_boot_ms` (milliseconds since the vehicle booted, simulated time on slidequad), as a
message hook on a pymavlink connection.
"""

from __future__ import annotations

import time


def now_s(master) -> float:
    """Seconds on the clock `master`'s waits count: simulated on a stepped connection, else the wall's."""
    clock = getattr(master, "clock_s", None)
    return clock() if clock is not None else time.monotonic()


class VehicleTime:
    """The latest simulated time heard from `system_id`'s autopilot (any vehicle if None).

        clock = VehicleTime(); master.message_hooks.append(clock.hook); ... clock.boot_s
    """

    def __init__(self, system_id: int | None = None, component_id: int = 1):
        self.system_id, self.component_id = system_id, component_id
        self.boot_ms: int | None = None  # None until a message with a time has been heard

    @property
    def boot_s(self) -> float | None:
        return None if self.boot_ms is None else self.boot_ms / 1000.0

    def handle(self, msg) -> None:
        if msg.get_type() == "BAD_DATA" or msg.get_srcComponent() != self.component_id \
                or self.system_id not in (None, msg.get_srcSystem()):
            return
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:  # the vehicle sends in time order; after a reboot it starts again from 0
            self.boot_ms = boot_ms

    def hook(self, _master, msg) -> None:
        """pymavlink's message_hooks signature."""
        self.handle(msg)
