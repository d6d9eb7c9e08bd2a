"""The client of a stepped vehicle's control channel (`slidequad-sitl --stepped PORT`, docs/timing.md).

    vehicle = StepClient(("127.0.0.1", 5555))
    vehicle.run_for(0.5)                        # -> simulated time after the step, in microseconds
    vehicle.run_until("armed", timeout_s=30)    # -> whether it held within 30 simulated seconds
    vehicle.pause()                             # answer what the link has brought, time held
    vehicle.time_us, vehicle.state(), vehicle.stop()

One JSON request a line, one reply a line, over loopback TCP; a reply with `ok` false raises
`StepError` (a GcsError) with the vehicle's text. Speaks only that protocol: it knows nothing of
the vehicle's code (the ground station talks to vehicles, it does not import them).
"""

from __future__ import annotations

import json
import socket
import time

from gcs_scripts.mission_client import GcsError

REPLY_TIMEOUT_S = 600.0  # wall seconds for one reply: a long run_until on a loaded machine, never forever
CONNECT_RETRY_S = 0.1


class StepError(GcsError):
    """The vehicle refused a request, or the channel broke; the text says which."""


class StepClient:
    """A connection to one stepped vehicle's control channel at `address` (host, port)."""

    def __init__(self, address: tuple[str, int], reply_timeout_s: float = REPLY_TIMEOUT_S,
                 connect_timeout_s: float = 0.0):
        """`connect_timeout_s`: wall seconds to keep trying while the vehicle boots (started at the same time)."""
        deadline = time.monotonic() + connect_timeout_s
        while True:
            try:
                self._sock = socket.create_connection(address, timeout=reply_timeout_s)
                break
            except OSError as exc:
                if time.monotonic() >= deadline:
                    raise StepError(f"no stepped vehicle at {address[0]}:{address[1]}: "
                                    f"{exc.strerror or exc}") from None
                time.sleep(CONNECT_RETRY_S)
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._file = self._sock.makefile("rb")
        self.address = address
        self.time_us = 0  # simulated time of the last reply

    def request(self, op: str, **fields) -> dict:
        """Send one request, return its reply (StepError if the vehicle refused it)."""
        try:
            self._sock.sendall(json.dumps({"op": op, **fields}).encode() + b"\n")
            line = self._file.readline()
        except OSError as exc:
            raise StepError(f"control channel {self.address[0]}:{self.address[1]}: {exc}") from None
        if not line:
            raise StepError(f"control channel {self.address[0]}:{self.address[1]} closed")
        reply = json.loads(line)
        self.time_us = reply.get("time_us", self.time_us)
        if not reply.get("ok"):
            raise StepError(reply.get("error", "refused"))
        return reply

    def time(self) -> int:
        return self.request("time")["time_us"]

    def pause(self) -> int:
        """The vehicle answers what it has received, at the time it holds; that time."""
        return self.request("pause")["time_us"]

    def run_for(self, seconds: float) -> int:
        return self.request("run_for", seconds=seconds)["time_us"]

    def run_until(self, condition: str, timeout_s: float) -> bool:
        return self.request("run_until", condition=condition, timeout_s=timeout_s)["met"]

    def state(self) -> dict:
        return self.request("state")

    def stop(self) -> None:
        """The vehicle exits (after its reply)."""
        self.request("stop")

    def close(self) -> None:
        self._file.close()
        self._sock.close()

    def __enter__(self) -> "StepClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
