"""A pymavlink connection to a stepped vehicle whose waits run the vehicle instead of the wall clock.

    master = SteppedConnection(mavutil.mavlink_connection(url), StepClient(("127.0.0.1", port)))

It is the connection in every other respect (attributes, `mav`, hooks, sending: all the wrapped
connection's). Only `recv_match` (and `wait_heartbeat`, which is one) differs: when nothing that matches has arrived, a blocking call
first lets the vehicle answer what was sent since the last step, at the time it holds (`pause`),
then runs it QUANTUM_S of simulated time at a time until a match arrives or `timeout` simulated
seconds have passed. `clock_s()` is that simulated time, which `gcs_clock.now_s` hands every wait
in gcs_scripts. The client sends only between steps, so the vehicle sees each message at a
simulated time fixed by the script and the flight alone: the run is the same run every time.

`vehicle` is anything with `time_us`, `pause()` and `run_for(seconds)`: a `StepClient`, or an
in-process stepped vehicle in a test.
"""

from __future__ import annotations

QUANTUM_S = 0.02  # the ground station's view is refreshed at 50 Hz of simulated time, as paced at 1x
US_PER_S = 1_000_000


class SteppedConnection:
    """`master` (a pymavlink connection) whose blocking receives step `vehicle`."""

    def __init__(self, master, vehicle, quantum_s: float = QUANTUM_S):
        if not quantum_s > 0:
            raise ValueError("the quantum must be positive")
        object.__setattr__(self, "_master", master)
        object.__setattr__(self, "_vehicle", vehicle)
        object.__setattr__(self, "_quantum_us", int(round(quantum_s * US_PER_S)))
        object.__setattr__(self, "_answered", master.mav.total_packets_sent)  # sent before the last pause or step

    def __getattr__(self, name):
        return getattr(self._master, name)

    def __setattr__(self, name, value):
        setattr(self._master, name, value)

    @property
    def vehicle(self):
        return self._vehicle

    def clock_s(self) -> float:
        """The vehicle's simulated time, seconds."""
        return self._vehicle.time_us / US_PER_S

    def _sent_since(self) -> bool:
        return self._master.mav.total_packets_sent != self._answered

    def _mark_answered(self) -> None:
        object.__setattr__(self, "_answered", self._master.mav.total_packets_sent)

    def recv_match(self, condition=None, type=None, blocking=False, timeout=None):
        """pymavlink's `recv_match`, with `timeout` in simulated seconds and the waiting spent stepping."""
        master, vehicle = self._master, self._vehicle
        end_us = None if timeout is None else vehicle.time_us + int(round(max(0.0, timeout) * US_PER_S))
        while True:
            msg = master.recv_match(condition=condition, type=type, blocking=False)
            if msg is not None or not blocking:
                return msg
            if self._sent_since():  # the answers first, at the time the vehicle holds
                self._mark_answered()
                vehicle.pause()
                continue
            now_us = vehicle.time_us
            if end_us is not None and now_us >= end_us:
                return None
            step_us = self._quantum_us if end_us is None else min(self._quantum_us, end_us - now_us)
            self._mark_answered()
            vehicle.run_for(step_us / US_PER_S)

    def wait_heartbeat(self, blocking=True, timeout=None):
        """pymavlink's `wait_heartbeat`, through the stepped `recv_match`."""
        return self.recv_match(type="HEARTBEAT", blocking=blocking, timeout=timeout)
