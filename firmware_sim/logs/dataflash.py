"""A streaming DataFlash writer: ArduPilot's binary log (.BIN), which pymavlink's DFReader,
`mavlogdump.py`, MAVExplorer and UAV Log Viewer read.

The layout (ArduPilot's AP_Logger LogStructure): every message is the two sync bytes 0xA3 0x95,
a uint8 message type, then its fields packed little-endian with no padding. The log describes
itself: type 128, FMT, gives each type's length (with the 3 header bytes), its four-letter name,
its format string (one letter per field: `Q` uint64, `f` float, `B` uint8, `L` int32 degrees x 1e7,
`e` int32 x 100, `N` char[16], `Z` char[64], ...) and its column names; a reader knows a type only
from its FMT, so FMT comes first. No library writes the format (pymavlink reads it only), hence
this one, a record at a time through a 64 KiB buffer.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

HEAD = b"\xa3\x95"
FMT_TYPE = 128
BUFFER_BYTES = 1 << 16
# format letter -> struct code (ArduPilot's; `L`, `e`, `c` are scaled integers, the writer's caller scales)
_CODES = {"b": "b", "B": "B", "h": "h", "H": "H", "i": "i", "I": "I", "f": "f", "d": "d", "n": "4s", "N": "16s",
          "Z": "64s", "c": "h", "C": "H", "e": "i", "E": "I", "L": "i", "M": "B", "q": "q", "Q": "Q"}


@dataclass(frozen=True)
class MessageType:
    """One message type: its number, name (at most 4 letters), format letters and column names."""

    type_id: int
    name: str
    format: str
    columns: tuple[str, ...]

    def __post_init__(self):
        if len(self.name) > 4 or len(self.format) != len(self.columns) or len(self.format) > 16:
            raise ValueError(f"{self.name}: a name of 1-4 letters and one column per format letter (at most 16)")

    @property
    def struct(self) -> struct.Struct:
        return struct.Struct("<3s" + "".join(_CODES[c] for c in self.format))


FMT = MessageType(FMT_TYPE, "FMT", "BBnNZ", ("Type", "Length", "Name", "Format", "Columns"))


class DataflashWriter:
    """Writes FMT for `types` at once; then `write(type_id, *values)` (text fields as bytes) and `close`."""

    def __init__(self, path: Path, types: tuple[MessageType, ...]):
        self.path = path
        self._file = open(path, "wb", buffering=BUFFER_BYTES)
        self._structs: dict[int, tuple[struct.Struct, bytes]] = {}
        for message in (FMT, *types):
            packer = message.struct
            self._structs[message.type_id] = (packer, HEAD + bytes([message.type_id]))
        for message in (FMT, *types):
            self.write(FMT_TYPE, message.type_id, self._structs[message.type_id][0].size, message.name.encode(),
                       message.format.encode(), ",".join(message.columns).encode())

    def write(self, type_id: int, *values) -> None:
        packer, head = self._structs[type_id]
        self._file.write(packer.pack(head, *values))

    def close(self) -> None:
        self._file.close()
