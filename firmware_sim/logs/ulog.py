"""A streaming ULog writer: PX4's log format (.ulg), which Flight Review, PlotJuggler and pyulog read.

The layout (docs.px4.io, "ULog File Format"): a 16-byte header (magic, version 1, the start time
in microseconds since boot), the flag-bits message, then the definitions (formats `F`, information
`I`, parameters `P`), then the data section: `A` subscribes a format under a message id, `D` is one
sample of it, `L` a logged text with its syslog level as an ASCII digit, `P` a parameter changed in
flight. Every message is a uint16 size, a uint8 type, the payload; fields are packed little-endian
with no padding, and every format starts with `uint64_t timestamp`.

pyulog can write a ULog too, but only a whole log held in memory; the vehicle's log is written as
it flies (a killed vehicle keeps what reached the disk), so this writes record by record through a
64 KiB buffer.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

MAGIC = b"ULog\x01\x12\x35"
FILE_VERSION = 1
BUFFER_BYTES = 1 << 16
_TYPES = {"int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i", "uint32_t": "I",
          "int64_t": "q", "uint64_t": "Q", "float": "f", "double": "d", "bool": "?", "char": "c"}
_MSG_HEADER = struct.Struct("<HB")
_FLAG_BITS = bytes(8) + bytes(8) + bytes(24)  # no compat or incompat flags, no appended data
LEVEL_EMERGENCY, LEVEL_ALERT, LEVEL_CRITICAL, LEVEL_ERROR = 0, 1, 2, 3
LEVEL_WARNING, LEVEL_NOTICE, LEVEL_INFO, LEVEL_DEBUG = 4, 5, 6, 7


@dataclass(frozen=True)
class Format:
    """A message format: its name and `(type, name)` fields, arrays as `float[3]`; the first field
    must be `uint64_t timestamp`. `pack(values)` wants the values flat, arrays unrolled."""

    name: str
    fields: tuple[tuple[str, str], ...]

    def __post_init__(self):
        if self.fields[:1] != (("uint64_t", "timestamp"),):
            raise ValueError(f"{self.name}: the first field must be uint64_t timestamp")

    @property
    def struct_codes(self) -> str:
        codes = []
        for kind, _ in self.fields:
            base, _, count = kind.partition("[")
            codes.append((count.rstrip("]") if count else "") + _TYPES[base])
        return "".join(codes)

    def definition(self) -> bytes:
        return (self.name + ":" + "".join(f"{kind} {name};" for kind, name in self.fields)).encode()


def _info_value(value) -> tuple[str, bytes]:
    if isinstance(value, str):
        data = value.encode()
        return f"char[{len(data)}]", data
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"information value {value!r}: a str or an int")
    return "int32_t", struct.pack("<i", value)


def _param(name: str, value: float, is_int: bool) -> bytes:
    key = f"{'int32_t' if is_int else 'float'} {name}".encode()
    return bytes([len(key)]) + key + (struct.pack("<i", int(value)) if is_int else struct.pack("<f", value))


class UlogWriter:
    """Writes the header and definitions at once, subscribes every format (msg id = its index);
    then `write(msg_id, values)`, `log(level, timestamp_us, text)`, `param(...)`, and `close`."""

    def __init__(self, path: Path, start_us: int, formats: tuple[Format, ...], info: dict,
                 params: list[tuple[str, float, bool]]):
        self.path = path
        self._file = open(path, "wb", buffering=BUFFER_BYTES)
        self._data = [struct.Struct("<HBH" + f.struct_codes) for f in formats]
        write = self._message
        self._file.write(MAGIC + bytes([FILE_VERSION]) + struct.pack("<Q", start_us))
        write(b"B", _FLAG_BITS)
        for fmt in formats:
            write(b"F", fmt.definition())
        for key, value in info.items():
            kind, data = _info_value(value)
            name = f"{kind} {key}".encode()
            write(b"I", bytes([len(name)]) + name + data)
        for name, value, is_int in params:
            write(b"P", _param(name, value, is_int))
        for msg_id, fmt in enumerate(formats):
            write(b"A", struct.pack("<BH", 0, msg_id) + fmt.name.encode())

    def _message(self, kind: bytes, payload: bytes) -> None:
        self._file.write(_MSG_HEADER.pack(len(payload), kind[0]) + payload)

    def write(self, msg_id: int, values) -> None:
        """One sample of format `msg_id`; `values` flat, the timestamp first."""
        packer = self._data[msg_id]
        self._file.write(packer.pack(packer.size - 3, 68, msg_id, *values))  # 68: 'D'

    def log(self, level: int, timestamp_us: int, text: str) -> None:
        self._message(b"L", struct.pack("<BQ", ord("0") + level, timestamp_us) + text.encode()[:255])

    def param(self, name: str, value: float, is_int: bool) -> None:
        self._message(b"P", _param(name, value, is_int))

    def close(self) -> None:
        self._file.close()
