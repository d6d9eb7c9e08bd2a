"""The kit's own ear on the vehicle: a loopback UDP port the vehicle sends its GCS telemetry to.

It only listens (it never sends, so the vehicle does not count it as a ground station and a test's
own client keeps its link to itself), parses with pymavlink's MAVLink 2 parser, and keeps per
system id what readiness and failure reports need: the last HEARTBEAT, HOME_POSITION, SYS_STATUS
and SYSTEM_TIME, and the last STATUSTEXTs (chunked texts joined as the spec says).
"""

from __future__ import annotations

import select
import socket
import threading
from collections import deque
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from slidequad_testing.ports import LOOPBACK

AUTOPILOT_COMPONENT = 1
TEXTS_KEPT = 50
RECV_BYTES = 65535
SELECT_S = 0.2
SEVERITY = {value: entry.name.removeprefix("MAV_SEVERITY_") for value, entry in mavlink.enums["MAV_SEVERITY"].items()}


@dataclass(frozen=True)
class StatusText:
    system_id: int
    severity: int
    text: str
    time_boot_ms: int | None  # the vehicle's simulated time of the last SYSTEM_TIME before it (None: none yet)

    def __str__(self) -> str:
        at = f" t={self.time_boot_ms / 1000:.1f}s" if self.time_boot_ms is not None else ""
        return f"[sysid {self.system_id}{at}] {SEVERITY.get(self.severity, self.severity)}: {self.text}"


@dataclass
class SystemSeen:
    """What the watch heard last from one vehicle."""

    heartbeat: object | None = None
    home: object | None = None
    sys_status: object | None = None
    time_boot_ms: int | None = None
    chunks: dict = field(default_factory=dict)  # STATUSTEXT id -> (severity, [texts])

    @property
    def armable(self) -> bool:
        """SYS_STATUS's health field has the pre-arm check bit: arming would pass (PX4's commander and
        ArduPilot set it so)."""
        status = self.sys_status
        return status is not None and bool(status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK)


class VehicleWatch:
    """Bound at once (the port is ours before the vehicle starts: no race); `start()` the reader."""

    def __init__(self):
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.bind((LOOPBACK, 0))
        self.port = self._socket.getsockname()[1]
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._lock = threading.Lock()
        self._systems: dict[int, SystemSeen] = {}
        self._texts: deque[StatusText] = deque(maxlen=TEXTS_KEPT)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"slidequad-watch-{self.port}", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._socket], [], [], SELECT_S)
            if not ready:
                continue
            try:
                data = self._socket.recv(RECV_BYTES)
            except OSError:
                return
            for msg in self._parser.parse_buffer(data) or ():
                self._handle(msg)

    def _handle(self, msg) -> None:
        if msg.get_srcComponent() != AUTOPILOT_COMPONENT:
            return
        kind = msg.get_type()
        with self._lock:
            seen = self._systems.setdefault(msg.get_srcSystem(), SystemSeen())
            if kind == "HEARTBEAT":
                seen.heartbeat = msg
            elif kind == "HOME_POSITION":
                seen.home = msg
            elif kind == "SYS_STATUS":
                seen.sys_status = msg
            elif kind == "SYSTEM_TIME":
                seen.time_boot_ms = msg.time_boot_ms
            elif kind == "STATUSTEXT":
                self._text(msg.get_srcSystem(), seen, msg)

    def _text(self, system_id: int, seen: SystemSeen, msg) -> None:
        """A whole text at once (id 0), or chunks of one id until the one shorter than the field."""
        text = msg.text.rstrip("\x00") if isinstance(msg.text, str) else msg.text.decode(errors="replace")
        chunk_id = getattr(msg, "id", 0)
        if chunk_id:
            severity, parts = seen.chunks.setdefault(chunk_id, (msg.severity, []))
            parts.append(text)
            if len(text) == 50:
                return
            del seen.chunks[chunk_id]
            text = "".join(parts)
        self._texts.append(StatusText(system_id, msg.severity, text, seen.time_boot_ms))

    def system(self, system_id: int) -> SystemSeen:
        """A copy of what was heard from `system_id` (empty if nothing)."""
        with self._lock:
            seen = self._systems.get(system_id, SystemSeen())
            return SystemSeen(seen.heartbeat, seen.home, seen.sys_status, seen.time_boot_ms)

    def status_texts(self, system_id: int | None = None) -> list[StatusText]:
        with self._lock:
            return [t for t in self._texts if system_id in (None, t.system_id)]

    def close(self) -> None:
        self._stop.set()
        if self._thread.ident is not None:
            self._thread.join(timeout=2.0)
        self._socket.close()
