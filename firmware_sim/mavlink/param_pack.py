"""The parameters as one file over MAVLink FTP: `@PARAM/param.pck`, ArduPilot's packed format,
which PX4 serves too (a ground station gets every value in a few FTP packets instead of one
PARAM_VALUE each; MAVProxy's `param ftp`, QGC for ArduPilot and PX4's MAVSDK tests read it).

The format (ArduPilot's AP_Filesystem_Param, PX4's mavlink FTP parameter file), little endian:
  header: u16 magic (0x671B, or 0x671C when defaults are included), u16 num_params (entries in
          this file), u16 total_params (parameters the vehicle has; in an upload: the file length)
  entry:  u8  type (low 4 bits: 1 INT8, 2 INT16, 3 INT32, 4 FLOAT) | flags << 4 (bit 0: a default
              follows the value)
          u8  common_len (low 4 bits: leading name bytes shared with the previous entry's name)
              | (name_len - 1) << 4 (the bytes of the name that follow)
          name_len bytes of name, then the value (1, 2 or 4 bytes by type), then the default of
          the same size if flagged
  Zero bytes before an entry are padding (no type is 0): PX4 and ArduPilot pad so a value (and
  its default) never straddles a read block, and so do we, for blocks of one FTP packet.
Ours are INT32 and FLOAT, the types PX4 declares and PARAM_VALUE carries, bit for bit what
PARAM_VALUE says (a float parameter's value as float32). The query `?withdefaults=1` adds the
default to the entries whose value differs from it (PX4 and ArduPilot compare the packed bytes; a
reader takes a missing default for the value); `start=N` and `count=C` cut a window of the table
as they do; anything else in the query is ignored, a bad value refuses the open.

Upload (PX4's rules): a client writes a param.pck whose total_params is its length, magic 0x671B,
entries without flags; the whole file is checked first (length, count, entry bounds) and a bad
one changes nothing. Then each entry is applied in order: a name the vehicle lacks is skipped
(both autopilots do, so a file from another vehicle loads what fits); an integer entry sets a
float parameter to its value, a float entry an integer parameter truncated toward zero; a value
the store refuses (out of range, or a float beyond int32 or not finite for an integer parameter)
fails the upload there, the entries before it staying set, as PX4's does. Each parameter that
changed is handed to `on_change(name, value)` (persisted like a PARAM_SET); the parameter server
announces it to every peer, as it announces every change (params.py).
"""

from __future__ import annotations

import math
import struct
from typing import Callable, NamedTuple

from firmware_sim.mavlink.params import value_from_wire
from slidequad_fc.params import INT32_MAX, INT32_MIN, PARAM_NAME_MAX_LEN, ParamError, ParamKind, ParamStore

PATH = "@PARAM/param.pck"
MAGIC, MAGIC_WITH_DEFAULTS = 0x671B, 0x671C
TYPE_INT8, TYPE_INT16, TYPE_INT32, TYPE_FLOAT = 1, 2, 3, 4
FLAG_DEFAULT = 0x1
HEADER = struct.Struct("<HHH")
U16_MAX = 0xFFFF  # the header counts and an upload's length are u16
_VALUE_FORMATS = {TYPE_INT8: "<b", TYPE_INT16: "<h", TYPE_INT32: "<i", TYPE_FLOAT: "<f"}
_TYPES = {ParamKind.INT32: TYPE_INT32, ParamKind.FLOAT: TYPE_FLOAT}


class PackError(ValueError):
    """An uploaded param.pck is malformed, or a value in it is refused."""


class Entry(NamedTuple):
    name: str
    type: int
    value: float  # an integer type's as a whole number


def is_param_path(path: str) -> bool:
    """`@PARAM/param.pck`, bare or with a query (a leading "/" allowed, as for every FTP path)."""
    path = path.lstrip("/")
    return path == PATH or path.startswith(PATH + "?")


def _query(path: str) -> dict[str, str]:
    _, _, query = path.partition("?")
    return dict(item.partition("=")[::2] for item in query.split("&") if item)


def _number(text: str) -> int:
    """strtoul as the autopilots read the query: the leading digits, 0 without any."""
    digits = len(text) - len(text.lstrip("0123456789"))
    return int(text[:digits]) if digits else 0


def _packed(kind: ParamKind, value: float) -> bytes:
    return struct.pack(_VALUE_FORMATS[_TYPES[kind]], int(value) if kind is ParamKind.INT32 else value)


def _common_prefix(previous: str, name: str) -> int:
    common = 0
    while common < min(len(previous), len(name)) and previous[common] == name[common]:
        common += 1
    return min(common, len(name) - 1)  # at least one name byte follows


def pack(store: ParamStore, *, with_defaults: bool = False, start: int = 0, count: int = 0,
         block_size: int = 239) -> bytes:
    """The param.pck of `store`'s current values (table order, from index `start`, `count` of
    them, 0 all), padded for reads of `block_size` bytes (see the module notes)."""
    definitions = list(store)[start:start + count if count else None]
    out = bytearray(HEADER.pack(MAGIC_WITH_DEFAULTS if with_defaults else MAGIC, len(definitions), len(store)))
    previous = ""
    for definition in definitions:
        value = _packed(definition.kind, store.get(definition.name))
        default = _packed(definition.kind, definition.default)
        data = value + default if with_defaults and default != value else value
        common = _common_prefix(previous, definition.name)
        suffix = definition.name[common:].encode("ascii")
        entry = bytes([_TYPES[definition.kind] | (FLAG_DEFAULT << 4 if len(data) > len(value) else 0),
                       common | (len(suffix) - 1) << 4]) + suffix + data
        end = (len(out) + len(entry)) % block_size
        if 0 < end < len(data):  # the data would cross into the next block
            out += bytes(len(data) - end)
        out += entry
        previous = definition.name
    return bytes(out)


def unpack_upload(data: bytes) -> list[Entry]:
    """The entries of an uploaded param.pck, or PackError (see the module notes)."""
    if len(data) < HEADER.size:
        raise PackError(f"{len(data)} bytes: shorter than the header")
    magic, num, length = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise PackError(f"magic 0x{magic:04X}, not 0x{MAGIC:04X}")
    if length != len(data):
        raise PackError(f"header says {length} bytes, {len(data)} received")
    entries, previous, at = [], "", HEADER.size
    while at < len(data):
        if data[at] == 0:  # padding
            at += 1
            continue
        if at + 2 > len(data):
            raise PackError(f"truncated entry at byte {at}")
        kind, flags, common, name_len = data[at] & 0x0F, data[at] >> 4, data[at + 1] & 0x0F, (data[at + 1] >> 4) + 1
        if flags or kind not in _VALUE_FORMATS:
            raise PackError(f"entry at byte {at}: type {kind}, flags {flags}")
        if common > len(previous) or common + name_len > PARAM_NAME_MAX_LEN:
            raise PackError(f"entry at byte {at}: name of {common} + {name_len} bytes after {previous!r}")
        value_format = _VALUE_FORMATS[kind]
        end = at + 2 + name_len + struct.calcsize(value_format)
        if end > len(data):
            raise PackError(f"truncated entry at byte {at}")
        name = previous[:common] + data[at + 2:at + 2 + name_len].decode("latin-1")
        (value,) = struct.unpack_from(value_format, data, end - struct.calcsize(value_format))
        entries.append(Entry(name, kind, value))
        previous, at = name, end
    if len(entries) != num:
        raise PackError(f"{len(entries)} entries, header says {num}")
    return entries


def _store_value(entry: Entry, store: ParamStore) -> float:
    """What `entry` sets its parameter to, before the store's own checks."""
    if store.definition(entry.name).kind is ParamKind.FLOAT:
        return value_from_wire(entry.value, store, entry.name) if entry.type == TYPE_FLOAT else float(entry.value)
    if entry.type == TYPE_FLOAT and not (math.isfinite(entry.value) and INT32_MIN <= entry.value < INT32_MAX + 1):
        raise PackError(f"{entry.name}: {entry.value} is beyond an int32")
    return float(math.trunc(entry.value))


class ParamPackFile:
    """`@PARAM/param.pck` of `store` for the FTP server: built at each open, applied at each
    completed upload. `on_change(name, value)` runs for each parameter an upload changed."""

    def __init__(self, store: ParamStore, on_change: Callable[[str, float], None] | None = None):
        self.store = store
        self._on_change = on_change

    claims = staticmethod(is_param_path)

    def content(self, path: str, block_size: int) -> bytes | None:
        """The file `path` names (its query read as the autopilots read it), or None: refused."""
        query = _query(path)
        start, count = _number(query.get("start", "")), _number(query.get("count", ""))
        with_defaults = _number(query.get("withdefaults", ""))
        if start >= len(self.store) or count >= U16_MAX or with_defaults > 1:
            return None
        return pack(self.store, with_defaults=with_defaults == 1, start=start, count=count, block_size=block_size)

    def write(self, data: bytes) -> None:
        """Apply an uploaded file; PackError says why it (or, from the entry named, the rest) was refused."""
        for entry in unpack_upload(data):
            if entry.name not in self.store:
                continue
            generation = self.store.generation
            try:
                value = self.store.set(entry.name, _store_value(entry, self.store))
            except ParamError as refusal:
                raise PackError(str(refusal)) from None
            if self.store.generation != generation and self._on_change is not None:
                self._on_change(entry.name, value)
