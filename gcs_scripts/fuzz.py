"""Hostile MAVLink traffic, seeded: what a broken radio, a buggy ground station or an attacker sends.

`HostileTraffic(seed).make(kind)` returns one `Hostile` datagram of a kind and what a correct
vehicle answers to it (`Expect`, or None: nothing at all). Every datagram is one a vehicle must
survive without changing its stored mission, its parameters, its mode or its flight:

wire kinds (never a valid message for the vehicle):
    garbage        random bytes, 1 to 1472 of them
    truncated      a valid packet cut short
    corrupted      a valid packet with one byte changed (the CRC catches it)
    bad_crc        a valid packet with its checksum changed
    unknown_id     a MAVLink 2 frame with a message id no dialect defines
    wrong_target   a valid state-changing message (arm, mission count, clear, parameter set,
                   mode) addressed to another system
request kinds (valid messages for the vehicle, each refused):
    unknown_command  COMMAND_LONG with an id no autopilot implements   -> ACK UNSUPPORTED
    bad_arm          COMPONENT_ARM_DISARM, param1 neither 0 nor 1    -> ACK DENIED
    bad_interval     SET_MESSAGE_INTERVAL with NaN or inf            -> ACK DENIED
    absurd_count     MISSION_COUNT of 65535                          -> MISSION_ACK NO_SPACE
    stray_item       MISSION_ITEM_INT no upload asked for            -> MISSION_ACK, not ACCEPTED
    bad_param        PARAM_SET of an unknown name, or NaN/inf/huge   -> PARAM_ERROR, or no change
    bad_current      MISSION_SET_CURRENT beyond any plan             -> no MISSION_CURRENT change
    partial_upload   MISSION_COUNT and some items, never the last    -> the upload times out
live-control kinds (among the request kinds: valid messages whose live control no vehicle may fly
as sent; the answers are PX4's, and a vehicle neither in OFFBOARD nor GUIDED flies none of them):
    bad_setpoint        SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT with NaN or inf in a used field,
                        undefined type_mask bits, an unsupported frame, a latitude beyond 90 deg, or
                        nothing controlled   -> ignored (undefined bits: read as the defined ones say);
                                                the last: "SET_POSITION_TARGET_LOCAL_NED invalid"
    bad_attitude_target SET_ATTITUDE_TARGET with a zero, tiny, non-unit or non-finite quaternion,
                        non-finite or out-of-range thrust, undefined type_mask bits  -> dropped or clamped
    foreign_setpoint    a well-formed setpoint or stick message for another system or component
                                                                     -> ignored
    idle_setpoint       a well-formed setpoint outside OFFBOARD / GUIDED  -> kept (PX4) or dropped, not flown
    bad_sticks          MANUAL_CONTROL beyond +-1000 (thrust below 0 or beyond 1000, INT16 extremes),
                        RC_CHANNELS_OVERRIDE with any PWM            -> clamped, or not a stick PX4 maps

Messages are packed by pymavlink; the damage is done to the packed bytes afterwards.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

WIRE_KINDS = ("garbage", "truncated", "corrupted", "bad_crc", "unknown_id", "wrong_target")
LIVE_KINDS = ("bad_setpoint", "bad_attitude_target", "foreign_setpoint", "idle_setpoint", "bad_sticks")
REQUEST_KINDS = ("unknown_command", "bad_arm", "bad_interval", "absurd_count", "stray_item", "bad_param",
                 "bad_current", "partial_upload") + LIVE_KINDS
KINDS = WIRE_KINDS + REQUEST_KINDS
MAX_DATAGRAM_BYTES = 1472
UNKNOWN_COMMAND_IDS = (1, 7, 999, 30_000, 65_000)  # in no dialect's MAV_CMD
BAD_FLOATS = (math.nan, math.inf, -math.inf, 3.0e38, -3.0e38)
MAVLINK2_HEADER_BYTES = 10
T = mavlink
POSITION_IGNORE = T.POSITION_TARGET_TYPEMASK_X_IGNORE | T.POSITION_TARGET_TYPEMASK_Y_IGNORE | \
    T.POSITION_TARGET_TYPEMASK_Z_IGNORE
VELOCITY_IGNORE = T.POSITION_TARGET_TYPEMASK_VX_IGNORE | T.POSITION_TARGET_TYPEMASK_VY_IGNORE | \
    T.POSITION_TARGET_TYPEMASK_VZ_IGNORE
ACCELERATION_IGNORE = T.POSITION_TARGET_TYPEMASK_AX_IGNORE | T.POSITION_TARGET_TYPEMASK_AY_IGNORE | \
    T.POSITION_TARGET_TYPEMASK_AZ_IGNORE
YAW_IGNORES = T.POSITION_TARGET_TYPEMASK_YAW_IGNORE | T.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
POSITION_ONLY = VELOCITY_IGNORE | ACCELERATION_IGNORE | YAW_IGNORES
VELOCITY_ONLY = POSITION_IGNORE | ACCELERATION_IGNORE | YAW_IGNORES
POSITION_MASK_UNDEFINED = 0xF000  # POSITION_TARGET_TYPEMASK ends at bit 11 (YAW_RATE_IGNORE)
ATTITUDE_MASK_UNDEFINED = 0x18  # bits 3 and 4 of ATTITUDE_TARGET_TYPEMASK are not defined
BODY_RATES_IGNORE = (T.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                     | T.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                     | T.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
BAD_QUATERNIONS = ((0.0, 0.0, 0.0, 0.0), (1e-4, 0.0, 0.0, 0.0), (2.0, 0.0, 0.0, 0.0), (0.5, 0.5, 0.5, 0.6),
                   (math.nan, 0.0, 0.0, 0.0), (1.0, math.inf, 0.0, 0.0))
NOTHING_CONTROLLED_TEXT = "SET_POSITION_TARGET_LOCAL_NED invalid"  # PX4's critical STATUSTEXT
INT16_MIN, INT16_MAX = -32768, 32767


@dataclass(frozen=True)
class Expect:
    """The reply a correct vehicle sends: a message type and the fields it must have."""

    message_type: str
    fields: tuple = ()  # (name, value) pairs
    refused: bool = False  # MISSION_ACK: any type but ACCEPTED

    def matches(self, msg) -> bool:
        if msg.get_type() != self.message_type:
            return False
        if self.refused and msg.type == mavlink.MAV_MISSION_ACCEPTED:
            return False
        return all(getattr(msg, name) == value for name, value in self.fields)


@dataclass(frozen=True)
class Hostile:
    kind: str
    datagram: bytes
    expect: Expect | None


class _Sink:
    def write(self, data: bytes) -> None:
        raise RuntimeError("packed by hand into datagrams")


class HostileTraffic:
    """Hostile datagrams for the vehicle (`target_system`, `target_component`), from
    (`source_system`, `source_component`), drawn from `seed`'s own stream."""

    def __init__(self, seed: int, target_system: int = 1, target_component: int = 1,
                 source_system: int = 66, source_component: int = mavlink.MAV_COMP_ID_MISSIONPLANNER):
        self._rng = random.Random(seed)
        self._mav = mavlink.MAVLink(_Sink(), source_system, source_component)
        self.target_system, self.target_component = target_system, target_component
        self._makers = {
            "garbage": self._garbage, "truncated": self._truncated, "corrupted": self._corrupted,
            "bad_crc": self._bad_crc, "unknown_id": self._unknown_id, "wrong_target": self._wrong_target,
            "unknown_command": self._unknown_command, "bad_arm": self._bad_arm,
            "bad_interval": self._bad_interval, "absurd_count": self._absurd_count,
            "stray_item": self._stray_item, "bad_param": self._bad_param, "bad_current": self._bad_current,
            "partial_upload": self._partial_upload, "bad_setpoint": self._bad_setpoint,
            "bad_attitude_target": self._bad_attitude_target, "foreign_setpoint": self._foreign_setpoint,
            "idle_setpoint": self._idle_setpoint, "bad_sticks": self._bad_sticks,
        }

    def stream(self, kinds=KINDS):
        """An endless mix of `kinds`, each equally likely."""
        while True:
            yield self.make(self._rng.choice(kinds))

    def make(self, kind: str) -> Hostile:
        if kind not in self._makers:
            raise ValueError(f"unknown hostile kind {kind!r}; the kinds are {', '.join(KINDS)}")
        datagram, expect = self._makers[kind]()
        return Hostile(kind, datagram, expect)

    # ------------------------------------------------------------------ helpers
    def _pack(self, message) -> bytes:
        packet = message.pack(self._mav)
        self._mav.seq = (self._mav.seq + 1) % 256
        return packet

    def _valid_packet(self) -> bytes:
        return self._pack(self._wrong_target_message(self.target_system))

    def _other_system(self) -> int:
        return self._rng.choice([s for s in (2, 3, 42, 200, 254) if s != self.target_system])

    def _wrong_target_message(self, system: int):
        rng = self._rng
        return rng.choice((
            lambda: mavlink.MAVLink_command_long_message(system, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                         1, 21196, 0, 0, 0, 0, 0),
            lambda: mavlink.MAVLink_mission_count_message(system, 1, rng.randrange(0, 100)),
            lambda: mavlink.MAVLink_mission_clear_all_message(system, 1),
            lambda: mavlink.MAVLink_param_set_message(system, 1, b"MPC_XY_CRUISE", rng.uniform(1, 10),
                                                      mavlink.MAV_PARAM_TYPE_REAL32),
            lambda: mavlink.MAVLink_set_mode_message(system, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                     rng.randrange(0, 1 << 24)),
        ))()

    def _command(self, command: int, *params: float):
        values = list(params) + [0.0] * (7 - len(params))
        return mavlink.MAVLink_command_long_message(self.target_system, self.target_component, command, 0, *values)

    # ------------------------------------------------------------------ wire kinds
    def _garbage(self):
        size = self._rng.randint(1, MAX_DATAGRAM_BYTES)
        return self._rng.randbytes(size), None

    def _truncated(self):
        packet = self._valid_packet()
        return packet[:self._rng.randrange(1, len(packet))], None

    def _corrupted(self):
        packet = bytearray(self._valid_packet())
        index = self._rng.randrange(1, len(packet))  # the magic byte left alone: a frame the parser reads
        packet[index] ^= self._rng.randrange(1, 256)
        return bytes(packet), None

    def _bad_crc(self):
        packet = bytearray(self._valid_packet())
        packet[-1] ^= 0xFF
        return bytes(packet), None

    def _unknown_id(self):
        packet = bytearray(self._valid_packet())
        packet[7:10] = self._rng.randrange(0x800000, 0xFFFFFF).to_bytes(3, "little")  # msgid, MAVLink 2
        return bytes(packet), None

    def _wrong_target(self):
        return self._pack(self._wrong_target_message(self._other_system())), None

    # ------------------------------------------------------------------ request kinds
    def _unknown_command(self):
        command = self._rng.choice(UNKNOWN_COMMAND_IDS)
        return (self._pack(self._command(command, *self._rng.choices(BAD_FLOATS + (0.0, 1.0), k=7))),
                Expect("COMMAND_ACK", (("command", command), ("result", mavlink.MAV_RESULT_UNSUPPORTED))))

    def _bad_arm(self):
        value = self._rng.choice((math.nan, math.inf, -1.0, 0.5, 2.0))
        return (self._pack(self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, value, 21196)),
                Expect("COMMAND_ACK", (("command", mavlink.MAV_CMD_COMPONENT_ARM_DISARM),
                                       ("result", mavlink.MAV_RESULT_DENIED))))

    def _bad_interval(self):
        message_id = self._rng.choice((mavlink.MAVLINK_MSG_ID_ATTITUDE, math.nan, math.inf))
        interval = self._rng.choice((math.nan, math.inf, -math.inf))
        return (self._pack(self._command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, message_id, interval)),
                Expect("COMMAND_ACK", (("command", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL),
                                       ("result", mavlink.MAV_RESULT_DENIED))))

    def _absurd_count(self):
        return (self._pack(mavlink.MAVLink_mission_count_message(self.target_system, self.target_component, 65535)),
                Expect("MISSION_ACK", (("type", mavlink.MAV_MISSION_NO_SPACE),)))

    def _item(self, seq: int):
        rng = self._rng
        return mavlink.MAVLink_mission_item_int_message(
            self.target_system, self.target_component, seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, rng.choice(BAD_FLOATS + (0.0,)), 0.5, 0, math.nan,
            rng.randrange(-900_000_000, 900_000_000), rng.randrange(-1_800_000_000, 1_800_000_000),
            rng.choice(BAD_FLOATS + (10.0,)))

    def _stray_item(self):
        return self._pack(self._item(self._rng.randrange(0, 65535))), Expect("MISSION_ACK", refused=True)

    def _bad_param(self):
        rng = self._rng
        if rng.random() < 0.5:
            name = "ZZ_" + "".join(rng.choices("ABCDEFGHIJKLMNOPQRSTUVWXYZ_", k=rng.randint(1, 13)))
            value = rng.uniform(-1e6, 1e6)
        else:
            # REAL32 parameters: an integer one would be a type mismatch to PX4, answered by no PARAM_ERROR
            name, value = rng.choice(("MPC_XY_CRUISE", "MIS_TAKEOFF_ALT", "COM_DISARM_LAND")), rng.choice(BAD_FLOATS)
        message = mavlink.MAVLink_param_set_message(self.target_system, self.target_component, name.encode(), value,
                                                    mavlink.MAV_PARAM_TYPE_REAL32)
        return self._pack(message), Expect("PARAM_ERROR", (("param_id", name),))

    def _bad_current(self):
        message = mavlink.MAVLink_mission_set_current_message(self.target_system, self.target_component,
                                                              self._rng.randrange(1000, 65535))
        return self._pack(message), None

    def _partial_upload(self):
        count = self._rng.randint(2, 40)
        sent = self._rng.randrange(0, count - 1)  # never the last item: the upload never completes
        packets = [self._pack(mavlink.MAVLink_mission_count_message(self.target_system, self.target_component,
                                                                    count))]
        packets += [self._pack(self._item(seq)) for seq in range(sent)]
        datagram = b"".join(packets)
        while len(datagram) > MAX_DATAGRAM_BYTES:
            packets.pop()
            datagram = b"".join(packets)
        return datagram, None

    # ------------------------------------------------------------------ live-control kinds
    def _local_target(self, system: int, component: int, mask: int, frame: int = mavlink.MAV_FRAME_LOCAL_NED,
                      values=None):
        rng = self._rng
        values = values if values is not None else [rng.uniform(-5.0, 5.0) for _ in range(9)]
        return mavlink.MAVLink_set_position_target_local_ned_message(
            rng.randrange(0, 2**32), system, component, frame, mask, *values, rng.uniform(-3.0, 3.0), 0.0)

    def _bad_setpoint(self):
        rng = self._rng
        ours = (self.target_system, self.target_component)
        choice = rng.randrange(5)
        if choice == 0:  # NaN or inf in a used position or velocity field
            mask, used = rng.choice(((POSITION_ONLY, range(0, 3)), (VELOCITY_ONLY, range(3, 6))))
            values = [rng.uniform(-5.0, 5.0) for _ in range(9)]
            for index in rng.sample(used, rng.randint(1, 3)):
                values[index] = rng.choice(BAD_FLOATS)
            return self._pack(self._local_target(*ours, mask, values=values)), None
        if choice == 1:  # bits the type mask does not define
            mask = POSITION_MASK_UNDEFINED & rng.randrange(1, 16) << 12 | rng.randrange(0, 0x1000)
            return self._pack(self._local_target(*ours, mask)), None
        if choice == 2:  # a frame PX4 does not take (anything but LOCAL_NED and BODY_NED)
            frame = rng.choice((mavlink.MAV_FRAME_LOCAL_OFFSET_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED,
                                mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_LOCAL_ENU, rng.randrange(22, 256)))
            return self._pack(self._local_target(*ours, POSITION_ONLY, frame=frame)), None
        if choice == 3:  # no place on Earth, or no altitude
            lat = rng.choice((rng.randrange(900_000_001, 2**31), rng.randrange(-2**31, -900_000_000)))
            message = mavlink.MAVLink_set_position_target_global_int_message(
                0, *ours, mavlink.MAV_FRAME_GLOBAL_INT, POSITION_ONLY, lat, rng.randrange(-2**31, 2**31),
                rng.choice(BAD_FLOATS + (500.0,)), 0, 0, 0, 0, 0, 0, 0, 0)
            return self._pack(message), None
        nothing = POSITION_IGNORE | VELOCITY_IGNORE | ACCELERATION_IGNORE | rng.choice((0, YAW_IGNORES))
        return (self._pack(self._local_target(*ours, nothing)),
                Expect("STATUSTEXT", (("severity", mavlink.MAV_SEVERITY_CRITICAL), ("text", NOTHING_CONTROLLED_TEXT))))

    def _bad_attitude_target(self):
        rng = self._rng
        q, thrust = rng.choice(BAD_QUATERNIONS), rng.choice((0.5, 0.3))
        mask = BODY_RATES_IGNORE
        choice = rng.randrange(3)
        if choice == 1:
            q, thrust = (1.0, 0.0, 0.0, 0.0), rng.choice(BAD_FLOATS + (-1.0, 5.0))
        elif choice == 2:
            q, mask = (1.0, 0.0, 0.0, 0.0), BODY_RATES_IGNORE | ATTITUDE_MASK_UNDEFINED & rng.randrange(8, 32)
        message = mavlink.MAVLink_set_attitude_target_message(
            0, self.target_system, self.target_component, mask, q, rng.choice(BAD_FLOATS + (0.0,)),
            rng.choice(BAD_FLOATS + (0.0,)), rng.choice(BAD_FLOATS + (0.0,)), thrust)
        return self._pack(message), None

    def _foreign_setpoint(self):
        rng = self._rng
        system, component = rng.choice(((self._other_system(), self.target_component),
                                         (self.target_system, rng.choice((2, 100, 154, 200)))))
        message = rng.choice((
            lambda: self._local_target(system, component, POSITION_ONLY),
            lambda: mavlink.MAVLink_set_attitude_target_message(0, system, component, BODY_RATES_IGNORE,
                                                                (1.0, 0.0, 0.0, 0.0), 0, 0, 0, 0.6),
            lambda: mavlink.MAVLink_manual_control_message(self._other_system(), 1000, 0, 1000, 0, 0),
        ))()
        return self._pack(message), None

    def _idle_setpoint(self):
        rng = self._rng
        ours = (self.target_system, self.target_component)
        message = rng.choice((
            lambda: self._local_target(*ours, POSITION_ONLY, values=[rng.uniform(-5, 5), rng.uniform(-5, 5),
                                                                     -rng.uniform(1, 10), 0, 0, 0, 0, 0, 0]),
            lambda: self._local_target(*ours, VELOCITY_ONLY, values=[0, 0, 0, rng.uniform(-2, 2),
                                                                     rng.uniform(-2, 2), -1.0, 0, 0, 0]),
            lambda: mavlink.MAVLink_set_attitude_target_message(0, *ours, BODY_RATES_IGNORE, (1.0, 0.0, 0.0, 0.0),
                                                                0, 0, 0, rng.uniform(0.3, 1.0)),
        ))()
        return self._pack(message), None

    def _bad_sticks(self):
        rng = self._rng
        if rng.random() < 0.6:
            def axis() -> int:
                return rng.choice((INT16_MIN, INT16_MAX, rng.randint(-32768, -1001), rng.randint(1001, 32767)))
            message = mavlink.MAVLink_manual_control_message(self.target_system, axis(), axis(),
                                                             rng.choice((axis(), -1, -500)), axis(),
                                                             rng.randrange(0, 65536))
        else:
            message = mavlink.MAVLink_rc_channels_override_message(
                self.target_system, self.target_component, *(rng.randrange(1, 65535) for _ in range(18)))
        return self._pack(message), None
