"""The hot messages' MAVLink 2 encoder (encoder.py) against pymavlink's own `pack`, byte for byte: every
message it packs, at the edges of every field type (largest, smallest, all zeros truncated to one
byte, trailing zeros and extension fields, full arrays, NaN), every sequence number, and the
link's channel falling back to pymavlink for MAVLink 1 and signed packets."""

from __future__ import annotations

import random
import struct
import zlib

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.encoder import HOT_IDS, pack_v2, payload
from firmware_sim.mavlink.link import _Encoder, _Sink
from firmware_sim.mavlink.streams import DEFAULT_RATES_HZ

HOT_CLASSES = sorted((mavlink.mavlink_map[msg_id] for msg_id in HOT_IDS), key=lambda cls: cls.id)
FLOAT32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
INT_RANGES = {"int8_t": (-2 ** 7, 2 ** 7 - 1), "uint8_t": (0, 2 ** 8 - 1), "int16_t": (-2 ** 15, 2 ** 15 - 1),
              "uint16_t": (0, 2 ** 16 - 1), "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (0, 2 ** 32 - 1),
              "int64_t": (-2 ** 63, 2 ** 63 - 1), "uint64_t": (0, 2 ** 64 - 1), "uint8_t_mavlink_version": (0, 255)}


def reference(message, seq: int, system_id: int = 1, component_id: int = 1, mavlink1: bool = False) -> bytes:
    mav = mavlink.MAVLink(_Sink(), system_id, component_id)
    mav.seq = seq
    return message.pack(mav, force_mavlink1=mavlink1)


def array_length(cls, name: str) -> int:
    return cls.array_lengths[cls.ordered_fieldnames.index(name)]


def field_value(cls, name: str, kind: str):
    """A value of field `name` of `cls`: "max", "min", "zero", "nan" or "random" (seeded per call site)."""
    ftype = cls.fieldtypes[cls.fieldnames.index(name)]
    length = array_length(cls, name)
    if ftype == "char":
        return {"max": b"\xff" * length, "min": b"\x01" * length, "zero": b"", "nan": b"A",
                "random": bytes(random.randrange(32, 127) for _ in range(random.randrange(1, length + 1)))}[kind]

    def scalar():
        if ftype in ("float", "double"):
            limit = FLOAT32_MAX if ftype == "float" else 1.7976931348623157e308
            return {"max": limit, "min": -limit, "zero": 0.0, "nan": float("nan"),
                    "random": random.uniform(-1e6, 1e6)}[kind]
        low, high = INT_RANGES[ftype]
        return {"max": high, "min": low, "zero": 0, "nan": high, "random": random.randint(low, high)}[kind]

    return [scalar() for _ in range(length)] if length else scalar()


def field_values(cls, kind: str, only_first_nonzero: bool = False) -> list:
    """Constructor arguments of `cls`, every field of one `kind`; or only the first field on the wire
    so and every later one (extension fields too) zero."""
    values = [field_value(cls, name, kind) for name in cls.fieldnames]
    if only_first_nonzero:
        first = cls.ordered_fieldnames[0]
        values = [value if name == first else field_value(cls, name, "zero") for name, value in
                  zip(cls.fieldnames, values)]
    return values


def build(cls, kind: str):
    return cls(*field_values(cls, kind))


def test_the_hot_messages_are_those_the_default_streams_send_at_4_hz_or_more():
    expected = {msg_id for rates in DEFAULT_RATES_HZ.values() for msg_id, hz in rates.items() if hz >= 4.0}
    assert HOT_IDS == expected
    assert {mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
            mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT,
            mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS} <= HOT_IDS
    assert mavlink.MAVLINK_MSG_ID_HEARTBEAT not in HOT_IDS  # 1 Hz everywhere: pymavlink's


@pytest.mark.parametrize("cls", HOT_CLASSES, ids=lambda cls: cls.msgname)
@pytest.mark.parametrize("kind", ["max", "min", "zero", "nan", "random"])
def test_every_hot_message_packs_as_pymavlink_packs_it(cls, kind):
    random.seed(zlib.crc32(f"{cls.msgname} {kind}".encode()))
    for seq, system_id, component_id in ((0, 1, 1), (255, 255, 255), (17, 3, 191)):
        for only_first in (False, True):
            values = field_values(cls, kind, only_first)
            mine = pack_v2(cls(*values), seq, system_id, component_id)
            assert mine == reference(cls(*values), seq, system_id, component_id)


@pytest.mark.parametrize("cls", HOT_CLASSES, ids=lambda cls: cls.msgname)
def test_an_all_zero_payload_keeps_one_byte_and_trailing_zeros_are_cut(cls):
    packet = pack_v2(build(cls, "zero"), 0, 1, 1)
    assert packet[1] == 1 and len(packet) == 10 + 1 + 2
    assert packet == reference(build(cls, "zero"), 0)
    full = payload(build(cls, "max"))
    assert len(full) == cls.unpacker.size or full[-1] != 0  # nothing cut from a payload ending in non-zero


def test_extension_fields_are_carried_and_cut_only_when_zero():
    base = [7, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]  # ATTITUDE_QUATERNION's fields before repr_offset_q
    without = mavlink.MAVLink_attitude_quaternion_message(*base, [0.0] * 4)
    with_ext = mavlink.MAVLink_attitude_quaternion_message(*base, [0.0, 0.0, 0.0, 1.0])
    assert pack_v2(without, 5, 1, 1) == reference(mavlink.MAVLink_attitude_quaternion_message(*base, [0.0] * 4), 5)
    assert pack_v2(with_ext, 5, 1, 1) == reference(mavlink.MAVLink_attitude_quaternion_message(*base, [0.0, 0.0, 0.0,
                                                                                                      1.0]), 5)
    assert pack_v2(with_ext, 5, 1, 1)[1] == without.unpacker.size  # the whole payload
    assert pack_v2(without, 5, 1, 1)[1] == without.unpacker.size - 16


def test_a_short_array_is_refused_as_pymavlink_refuses_it():
    message = mavlink.MAVLink_actuator_output_status_message(1, 3, [1.0, 2.0])
    with pytest.raises(IndexError):
        reference(message, 0)
    with pytest.raises(IndexError):
        pack_v2(mavlink.MAVLink_actuator_output_status_message(1, 3, [1.0, 2.0]), 0, 1, 1)


def test_the_payload_is_packed_once_and_each_channel_adds_its_own_header():
    message = build(mavlink.MAVLink_attitude_message, "random")
    a, b = _Encoder(1, 1), _Encoder(1, 1)
    a.pack(message, False)  # a's sequence number moves on, b's does not
    first_b, second_a = b.pack(message, False), a.pack(message, False)
    assert first_b[10:-2] == second_a[10:-2] and first_b[4] == 0 and second_a[4] == 1
    assert first_b == reference(message, 0) and second_a == reference(message, 1)


def test_a_channel_numbers_its_packets_as_pymavlink_does_wrapping_at_256():
    encoder, mav = _Encoder(4, 1), mavlink.MAVLink(_Sink(), 4, 1)
    random.seed(3)
    for n in range(600):  # every fifth one pymavlink's: one sequence for both kinds
        cls = HOT_CLASSES[n % len(HOT_CLASSES)] if n % 5 else mavlink.MAVLink_heartbeat_message
        values = field_values(cls, random.choice(["max", "zero", "random"]))
        assert encoder.pack(cls(*values), False) == cls(*values).pack(mav), (n, cls.msgname)
        mav.seq = (mav.seq + 1) % 256


def test_mavlink1_and_signed_packets_are_pymavlink_s():
    message = mavlink.MAVLink_attitude_message(1000, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0)
    encoder = _Encoder(1, 1)
    assert encoder.pack(message, True) == reference(message, 0, mavlink1=True)
    key = bytes(range(32))
    encoder._mav.signing.secret_key, encoder._mav.signing.sign_outgoing = key, True
    encoder._mav.signing.link_id = 2
    packet = encoder.pack(mavlink.MAVLink_attitude_message(1000, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0), False)
    parser = mavlink.MAVLink(_Sink())
    parser.signing.secret_key = key
    parsed = parser.parse_char(packet)
    assert parsed.get_type() == "ATTITUDE" and parsed.get_signed() and parsed.get_link_id() == 2
    assert packet[2] & mavlink.MAVLINK_IFLAG_SIGNED and parsed.time_boot_ms == 1000


def test_the_crc_without_pymavlinks_c_function_is_the_same_crc():
    from firmware_sim.mavlink import encoder

    random.seed(5)
    for length in (0, 1, 9, 64, 280):
        data = bytes(random.randrange(256) for _ in range(length))
        assert encoder._crc(data) == encoder._crc_of_object(data) == mavlink._x25crc_slow(data).crc


@pytest.mark.parametrize("cls", HOT_CLASSES, ids=lambda cls: cls.msgname)
def test_the_channel_packs_every_hot_message_through_the_encoder(cls):
    """Even one with a field named `id` (HIGHRES_IMU), which hides the class's message id on the instance."""
    message = build(cls, "max")
    packet = _Encoder(1, 1).pack(message, False)
    assert message.__dict__.get("_wire_payload") == packet[10:-2]
    assert packet == reference(build(cls, "max"), 0)
