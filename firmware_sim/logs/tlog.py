"""The MAVLink telemetry log (`.tlog`): every packet the vehicle sends or receives, timestamped.

The format QGroundControl, MAVProxy and pymavlink's `mavlogdump.py` read: per packet, a
big-endian uint64 Unix time in microseconds, then the packet's bytes exactly as pymavlink packed
or parsed them. The time is the Unix time of the boot (read once) plus the simulated time since
boot, so a lockstep or sped-up run logs simulated time, not the wall clock.
"""

from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import Callable

_STAMP = struct.Struct(">Q")  # the tlog record prefix, not a MAVLink message
BUFFER_BYTES = 1 << 16        # written in 64 KiB chunks: no system call per packet


class TlogWriter:
    """`record(packet)` appends one timestamped packet; `close` flushes. `now_us` is the simulated clock."""

    def __init__(self, path: Path, now_us: Callable[[], int], boot_unix_us: int | None = None):
        self.path = path
        self._now_us = now_us
        self._boot_unix_us = time.time_ns() // 1000 if boot_unix_us is None else boot_unix_us
        self._file = open(path, "wb", buffering=BUFFER_BYTES)

    def record(self, packet: bytes) -> None:
        self._file.write(_STAMP.pack(self._boot_unix_us + self._now_us()) + packet)

    def close(self) -> None:
        self._file.close()
