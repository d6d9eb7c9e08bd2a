"""What pymavlink 2.4.50's dialects lack: the plan ids of the mission protocol, and two messages.

common.xml has since added MAVLink 2 extension fields for them: MISSION_ACK.opaque_id and
MISSION_COUNT.opaque_id (uint32, after mission_type), MISSION_CURRENT.mission_id, fence_id and
rally_points_id (uint32 each, after mission_mode). Extension fields follow the base payload and
take no part in CRC_EXTRA, so the same message with them appended is valid for every parser: one
that knows them (MAVSDK, QGC: they detect plan changes by them) reads them, one that does not
(pymavlink 2.4.50) reads the fields it knows and ignores the rest. Over MAVLink 1 they are left
off, as MAVLink 1 has no extensions.

Once pymavlink's dialect has the fields, its own classes should be used: the import fails then,
instead of appending the fields twice.

The messages: PROTOCOL_VERSION (300; older QGC falls back to MAVLink 1 without it) and
COMPONENT_METADATA (397, component_metadata.py), as common.xml defines them (their CRC_EXTRA
computed as mavgen does: 217 and 182). A client whose dialect lacks them (pymavlink 2.4.50)
sees messages of an unknown id, which it skips.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink

_UINT32 = struct.Struct("<I")


def _assert_missing(message_class, field_name: str) -> None:
    if field_name in message_class.fieldnames:
        raise ImportError(f"pymavlink's {message_class.msgname} has {field_name} now: use its own class")


_assert_missing(mavlink.MAVLink_mission_ack_message, "opaque_id")
_assert_missing(mavlink.MAVLink_mission_count_message, "opaque_id")
_assert_missing(mavlink.MAVLink_mission_current_message, "mission_id")


def _pack_with(message, mav, base_payload: bytes, extensions: bytes, force_mavlink1: bool) -> bytes:
    payload = base_payload if force_mavlink1 else base_payload + extensions
    return message._pack(mav, message.crc_extra, payload, force_mavlink1=force_mavlink1)


class MissionAck(mavlink.MAVLink_mission_ack_message):
    """MISSION_ACK with opaque_id: the id of the plan an upload committed (0 otherwise)."""

    def __init__(self, target_system: int, target_component: int, type: int, mission_type: int, opaque_id: int):
        super().__init__(target_system, target_component, type, mission_type)
        self.opaque_id = opaque_id
        self._fieldnames = [*self.fieldnames, "opaque_id"]

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        base = self.unpacker.pack(self.target_system, self.target_component, self.type, self.mission_type)
        return _pack_with(self, mav, base, _UINT32.pack(self.opaque_id), force_mavlink1)


class MissionCount(mavlink.MAVLink_mission_count_message):
    """MISSION_COUNT with opaque_id: the id of the plan being downloaded."""

    def __init__(self, target_system: int, target_component: int, count: int, mission_type: int, opaque_id: int):
        super().__init__(target_system, target_component, count, mission_type)
        self.opaque_id = opaque_id
        self._fieldnames = [*self.fieldnames, "opaque_id"]

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        base = self.unpacker.pack(self.count, self.target_system, self.target_component, self.mission_type)
        return _pack_with(self, mav, base, _UINT32.pack(self.opaque_id), force_mavlink1)


_CURRENT_IDS = struct.Struct("<III")


class MissionCurrent(mavlink.MAVLink_mission_current_message):
    """MISSION_CURRENT with the ids of the stored mission, geofence and rally plans (0: none)."""

    def __init__(self, seq: int, total: int, mission_state: int, mission_mode: int, mission_id: int,
                 fence_id: int = 0, rally_points_id: int = 0):
        super().__init__(seq, total, mission_state, mission_mode)
        self.mission_id, self.fence_id, self.rally_points_id = mission_id, fence_id, rally_points_id
        self._fieldnames = [*self.fieldnames, "mission_id", "fence_id", "rally_points_id"]

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        base = self.unpacker.pack(self.seq, self.total, self.mission_state, self.mission_mode)
        ids = _CURRENT_IDS.pack(self.mission_id, self.fence_id, self.rally_points_id)
        return _pack_with(self, mav, base, ids, force_mavlink1)


class _Message(mavlink.MAVLink_message):
    """A whole message pymavlink lacks: `fieldnames` packed in that order by `_struct`."""

    id: int
    msgname: str
    fieldnames: list[str]
    crc_extra: int
    _struct: struct.Struct

    def __init__(self, *values):
        super().__init__(self.id, self.msgname)
        self._fieldnames = self.fieldnames
        for name, value in zip(self.fieldnames, values, strict=True):
            setattr(self, name, value)

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        values = [getattr(self, name) for name in self.fieldnames]
        payload = self._struct.pack(*(v.encode("ascii") if isinstance(v, str) else v for v in self._flat(values)))
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)

    @staticmethod
    def _flat(values):
        for value in values:
            yield from value if isinstance(value, (list, tuple)) else (value,)


class ProtocolVersion(_Message):
    """PROTOCOL_VERSION: version, min_version, max_version (100 = 1.0, 200 = 2.0), and the first 8
    bytes of the git hashes of the message definitions and the library (zeros: not known)."""

    id, msgname, crc_extra = 300, "PROTOCOL_VERSION", 217
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash", "library_version_hash"]
    _struct = struct.Struct("<HHH8B8B")


class ComponentMetadata(_Message):
    """COMPONENT_METADATA: time_boot_ms, file_crc (of the general metadata file) and its uri."""

    id, msgname, crc_extra = 397, "COMPONENT_METADATA", 182
    fieldnames = ["time_boot_ms", "file_crc", "uri"]
    _struct = struct.Struct("<II100s")
