"""The control channel of a stepped vehicle: one JSON request a line over loopback TCP, one JSON reply a line.

    {"op": "run_for", "seconds": 0.5}                          -> {"ok": true, "time_us": 500000, ...}
    {"op": "run_until", "condition": "armed", "timeout_s": 30} -> {"ok": true, "met": true, "time_us": ...}
    {"op": "pause"}   answer what the link has brought, time held -> {"ok": true, "time_us": ...}
    {"op": "time"}    {"op": "state"}    {"op": "stop"} (the vehicle exits after the reply)

Every reply carries `ok` and `time_us` (simulated time after the request), and the request's `id`
if it had one; a request that cannot be carried out (not JSON, not an object, an unknown op or key,
a bad duration or condition, a line over MAX_LINE_BYTES) gets `{"ok": false, "error": "..."}` and
changes nothing; the vehicle never stops for one. Requests are carried out one at a time, in the
order they arrive, from any number of connections.

While no request is being carried out the vehicle is paused, and the link is still served: what a
ground station sends is answered at once, at the paused time. Every step first handles what has
arrived on the link, so a MAVLink message a client sent before its step request is handled at the
step's first instant (docs/timing.md says why loopback delivery makes that hold).
"""

from __future__ import annotations

import json
import math
import selectors
import socket
from typing import Callable

from firmware_sim.stepping import conditions
from firmware_sim.stepping.vehicle import SteppedVehicle

MAX_LINE_BYTES = 4096
SEND_TIMEOUT_S = 5.0   # a client that stops reading is dropped after this, never waited for
IDLE_WAKE_S = 0.2      # how often a paused vehicle looks whether it was asked to stop (a signal)
_KEYS = {"time": set(), "pause": set(), "state": set(), "stop": set(),
         "run_for": {"seconds"}, "run_until": {"condition", "timeout_s"}}


class RequestError(ValueError):
    """A request the channel refuses; its text is the reply's `error`."""


class _Client:
    def __init__(self, sock: socket.socket):
        self.sock = sock
        self.buffer = bytearray()


class ControlServer:
    """Serves `vehicle`'s control channel on `host:port` (0: a free port; see `address`)."""

    def __init__(self, vehicle: SteppedVehicle, port: int = 0, host: str = "127.0.0.1"):
        self.vehicle = vehicle
        self._listener = socket.create_server((host, port))
        self._listener.setblocking(False)
        self.address: tuple[str, int] = self._listener.getsockname()[:2]
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._listener, selectors.EVENT_READ, self._accept)
        mavlink = vehicle.sitl.mavlink
        if mavlink is not None:  # served while paused: readable whenever an endpoint is
            self._selector.register(mavlink.link.fileno(), selectors.EVENT_READ, lambda _key: vehicle.pause())
        self._clients: list[_Client] = []
        self.stopped = False

    def serve(self, should_stop: Callable[[], bool] = lambda: False) -> None:
        """Until a `stop` request, `should_stop()` or the vehicle's own stop."""
        while not (self.stopped or self.vehicle.stopped or should_stop()):
            for key, _ in self._selector.select(IDLE_WAKE_S):
                key.data(key)
                if self.stopped:
                    break

    def close(self) -> None:
        for client in list(self._clients):
            self._drop(client)
        self._selector.close()
        self._listener.close()

    # ------------------------------------------------------------------ connections
    def _accept(self, _key) -> None:
        try:
            sock, _ = self._listener.accept()
        except (BlockingIOError, InterruptedError):
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        client = _Client(sock)
        self._clients.append(client)
        self._selector.register(sock, selectors.EVENT_READ, lambda _key: self._read(client))

    def _drop(self, client: _Client) -> None:
        if client in self._clients:
            self._clients.remove(client)
            self._selector.unregister(client.sock)
            client.sock.close()

    def _read(self, client: _Client) -> None:
        try:
            data = client.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop(client)
            return
        client.buffer += data
        while not self.stopped:
            line, sep, rest = bytes(client.buffer).partition(b"\n")
            if len(line) > MAX_LINE_BYTES:  # answered, then the connection is closed
                if self._reply(client, self._error(None, f"request longer than {MAX_LINE_BYTES} bytes")):
                    self._drop(client)
                return
            if not sep:
                return
            client.buffer = bytearray(rest)
            if line.strip() and not self._reply(client, self.handle(line)):
                return

    def _reply(self, client: _Client, reply: dict) -> bool:
        """Send `reply`; False (and the client dropped) if it cannot take it within SEND_TIMEOUT_S."""
        try:
            client.sock.settimeout(SEND_TIMEOUT_S)
            client.sock.sendall(json.dumps(reply).encode() + b"\n")
            client.sock.setblocking(False)
            return True
        except OSError:
            self._drop(client)
            return False

    # ------------------------------------------------------------------ requests
    def handle(self, line: bytes) -> dict:
        """The reply to one request line (see the module notes)."""
        request_id = None
        try:
            try:
                request = json.loads(line)
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise RequestError(f"not a JSON line: {exc}") from None
            except RecursionError:  # nested deeper than the parser goes: no request is
                raise RequestError("not a request: nested too deep") from None
            if not isinstance(request, dict):
                raise RequestError('a request is a JSON object, e.g. {"op": "run_for", "seconds": 1}')
            request_id = request.pop("id", None)
            reply = self._carry_out(request)
        except (RequestError, ValueError) as exc:
            return self._error(request_id, str(exc))
        reply.update(ok=True, time_us=self.vehicle.time_us)
        if request_id is not None:
            reply["id"] = request_id
        return reply

    def _error(self, request_id, text: str) -> dict:
        reply = {"ok": False, "error": text, "time_us": self.vehicle.time_us}
        if request_id is not None:
            reply["id"] = request_id
        return reply

    def _carry_out(self, request: dict) -> dict:
        op = request.pop("op", None)
        if op not in _KEYS:
            raise RequestError(f"unknown op {op!r}; one of: {', '.join(_KEYS)}")
        extra, missing = set(request) - _KEYS[op], _KEYS[op] - set(request)
        if extra or missing:
            raise RequestError(f"{op} takes {sorted(_KEYS[op]) or 'nothing'}"
                               + (f"; unknown {sorted(extra)}" if extra else "")
                               + (f"; missing {sorted(missing)}" if missing else ""))
        vehicle = self.vehicle
        if op == "run_for":
            vehicle.run_for(_seconds("seconds", request["seconds"]))
            return {}
        if op == "run_until":
            holds = conditions.parse(request["condition"])
            return {"met": vehicle.run_until(holds, _seconds("timeout_s", request["timeout_s"]))}
        if op == "pause":
            vehicle.pause()
            return {}
        if op == "state":
            return vehicle.state()
        if op == "stop":
            self.stopped = True
        return {}


MAX_STEP_S = 24 * 3600.0  # one request's simulated time at most: a typo of a few zeros is refused, not run


def _seconds(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not 0 <= value <= MAX_STEP_S:
        raise RequestError(f"{name}: 0 to {MAX_STEP_S:g} seconds, not {value!r}")
    return float(value)


def serve_stepped(sitl, port: int = 0, announce: Callable[[str], None] = print) -> None:
    """`slidequad-sitl --stepped PORT`: drive `sitl` (unstarted, timing STEPPED) from its control
    channel on loopback until a `stop` request or `sitl.stop()` (a signal)."""
    server = ControlServer(SteppedVehicle(sitl), port)
    try:
        host, bound = server.address
        announce(f"slidequad-sitl: stepped: simulated time moves only when told; control channel tcp {host}:{bound} "
                 f"(one JSON request a line: run_for, run_until, pause, time, state, stop)")
        server.serve()
    finally:
        server.close()
