"""MAVLink 2 packing of the streamed telemetry's hot messages, cheaper than pymavlink's and byte for byte the same.

pymavlink packs a message in some twenty Python steps (a header object, a bytearray grown three
times, a CRC object, a loop trimming trailing zeros), and the transmit task packs each message
once per endpoint: at the default streams that was half of the task. Here the layout of each
message class is read once from pymavlink's own definition of it (its `unpacker` struct, wire-order
`ordered_fieldnames`, `array_lengths`, `fieldtypes` and `crc_extra`); packing is then one struct
call for the payload, one `rstrip` for MAVLink 2's trailing-zero truncation, one for the header and
one CRC (pymavlink's own CRC-16/MCRF4XX, over header, payload and CRC extra).

The payload does not depend on the endpoint, so it is packed once per message and kept on the
message (`_wire_payload`); each endpoint adds only its header (its own sequence number) and CRC.
Messages are values here: the builders make a fresh one for every send, none is changed after it
has been sent.

Only the messages the default stream tables send at HOT_RATE_HZ or more are packed here
(`HOT_IDS`); every other message, every MAVLink 1 packet and every signed one is pymavlink's.
"""

from __future__ import annotations

import struct
from operator import attrgetter

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.streams import DEFAULT_RATES_HZ

HOT_RATE_HZ = 4.0
HOT_IDS = frozenset(msg_id for rates in DEFAULT_RATES_HZ.values() for msg_id, hz in rates.items() if hz >= HOT_RATE_HZ)
MAGIC_V2 = 0xFD
_HEADER_V2 = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sysid, compid, msgid (24 bits)
_CRC = struct.Struct("<H")


class _Layout:
    """How one message class goes on the wire: its values in wire order, its struct, its CRC extra."""

    __slots__ = ("values", "struct", "crc_extra", "msg_id")

    def __init__(self, cls):
        self.struct = cls.unpacker
        self.crc_extra = bytes((cls.crc_extra,))
        self.msg_id = cls.id
        self.values = _values_getter(cls)


def _values_getter(cls):
    """A function of a message returning its field values flattened in wire order, as `cls.pack`
    passes them to the struct: a char array as its raw bytes, any other array element by element."""
    names, arrays = [], []
    for index, (name, length) in enumerate(zip(cls.ordered_fieldnames, cls.array_lengths)):
        is_char = cls.fieldtypes[cls.fieldnames.index(name)] == "char"
        names.append(f"_{name}_raw" if length and is_char else name)
        if length and not is_char:
            arrays.append((index, length))
    getter = attrgetter(*names)
    if len(names) == 1:
        return lambda message: (getter(message),)
    if not arrays:
        return getter
    array_at = dict(arrays)

    def values(message) -> list:
        flat = []
        for index, value in enumerate(getter(message)):
            length = array_at.get(index)
            if length is None:
                flat.append(value)
            else:
                flat.extend(value[k] for k in range(length))  # as pymavlink indexes: a short array fails
        return flat

    return values


_LAYOUTS: dict[type, _Layout] = {}


def _layout(cls) -> _Layout:
    layout = _LAYOUTS.get(cls)
    if layout is None:
        layout = _LAYOUTS[cls] = _Layout(cls)
    return layout


def payload(message) -> bytes:
    """The MAVLink 2 payload of `message`, trailing zeros cut (at least one byte kept); packed once."""
    packed = getattr(message, "_wire_payload", None)
    if packed is None:
        layout = _layout(type(message))
        raw = layout.struct.pack(*layout.values(message))
        packed = message._wire_payload = raw.rstrip(b"\0") or raw[:1]
    return packed


def pack_v2(message, seq: int, system_id: int, component_id: int) -> bytes:
    """The unsigned MAVLink 2 packet of `message`, as pymavlink's `pack` makes it with that sequence number."""
    layout = _layout(type(message))
    body = payload(message)
    msg_id = layout.msg_id
    frame = _HEADER_V2.pack(MAGIC_V2, len(body), 0, 0, seq, system_id, component_id, msg_id & 0xFFFF, msg_id >> 16) \
        + body
    return frame + _CRC.pack(_crc(frame[1:] + layout.crc_extra))


def _crc_of_object(data: bytes) -> int:
    return mavlink.x25crc(data).crc


# pymavlink's CRC-16/MCRF4XX: its C function when it has one (fastcrc), called without the object around it
_crc = (lambda data: mavlink.mcrf4xx(data, 0xFFFF)) if getattr(mavlink, "mcrf4xx", None) else _crc_of_object
