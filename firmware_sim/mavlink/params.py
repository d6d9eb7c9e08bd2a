"""The vehicle side of the MAVLink parameter microservice: list, read by name or index, write,
and the announcement of changed values.

Same shape as the mission server (firmware_sim.mavlink.mission): no sockets or clocks of its own;
the link hands it each decoded message with the peer it came from (`handle`), calls `update` at
its own rate (for the paced list stream, and to notice and announce changes of the store), and
gives it a `send(message, target)`;
BROADCAST (None) means every peer. Its `now_us` is the vehicle's wall clock: the pacing protects
the GCS's link, which runs on wall time. The requester's ids are read from the message header. Spec: mavlink-devguide
services/parameter.md. QGC and MAVProxy re-send a PARAM_SET until the echoed PARAM_VALUE matches, and
read `param_count`/`param_index` once per session, so both stay fixed for the store's life.

Types and encoding. A parameter goes out with the type it is declared with (`ParamDef.kind`):
MAV_PARAM_TYPE_REAL32 or MAV_PARAM_TYPE_INT32, the two types PX4 declares. How an INT32 sits in
the float param_value follows the profile's AUTOPILOT_VERSION capability (`encoding`):
- PARAM_ENCODE_BYTEWISE (px4, generic): the int32's four bytes in the float's place (PX4 copies
  the memory; pymavlink, MAVSDK, MAVProxy and QGC decode by the type). A PARAM_SET is read the
  same way, and only with the parameter's own type: any other param_type changes nothing and gets
  no PARAM_VALUE (PX4's handler logs the mismatch and answers nothing); we add the STATUSTEXT
  every refusal carries, but no PARAM_ERROR: pymavlink 2.4.50's common.xml has no TYPE_MISMATCH.
- PARAM_ENCODE_C_CAST (ardupilot): the value cast to float, and PARAM_SET's param_type ignored,
  its value cast back the way AP_Param::set_float does (nudged 0.01 away from zero, truncated
  toward zero, clamped to int32), so 2.999999 is 3 and 2.5 is 2. ArduPilot reports
  INT8/INT16/INT32 after its AP_Int8/16/32; ours are all INT32 (MAVProxy and QGC read every
  C-cast integer type alike).
The float32 in between carries every int32 bytewise except the signalling-NaN patterns, which
pymavlink's float field quiets (-8388607..-4194305 and 2139095041..2143289343): no parameter's
range may reach them (tests/mavlink/test_mavlink_params.py checks the table). `param_count` is the
table's length and `param_index` the table order, both fixed for the life of the store (the
protocol requires an invariant table).

float32 on the wire, float64 in the store (REAL32). A value off the wire is taken as the float64 the GCS
meant (`value_from_wire`): the current value or a bound if it has the same float32 (so writing
back what was read is no change, and writing the maximum is not refused because float32(pi) >
pi), else the shortest decimal with that float32 (a user typing 0.1 gets 0.1, not 0.100000001).

Timing. PARAM_REQUEST_LIST opens a stream to the requester that `update` paces at one
PARAM_VALUE per PARAM_INTERVAL_US = 2 ms (500/s: 200 parameters in 0.4 s; about 150 kbit/s, a
few percent of PX4 SITL's 4 Mbit/s GCS link, inside the devguide's "30 - 50 percent of the
bandwidth"), independent of how often `update` runs; at most PARAM_BURST = 10 go out in one
call, so a stalled loop does not flood the link when it resumes. A second REQUEST_LIST from the
same peer restarts its stream at index 0; peers (sysid, compid) stream independently, so QGC and
MAVProxy connecting together both get complete lists.

Decisions:
- List and read answers go to the requester's link only (PX4 and ArduPilot answer on the
  requesting channel; the devguide's "broadcast" would multiply a 200-message list by the peers).
- PARAM_SET, accepted or refused (but for a bytewise type mismatch, above), is answered by a
  PARAM_VALUE with the value now held (devguide "Write Parameters": "even if the write operation
  fails ... the current/unchanged parameter value"): broadcast (`echo_broadcast`, the devguide's
  and ArduPilot's way) or, as PX4's parameter manager answers it, on the requester's link only.
  GCSs retry until the echo matches.
- Every change of the store, whoever made it (a PARAM_SET, an FTP upload of param.pck, the flight
  code's own calibration writing CAL_BARO0_OFF), is announced: a PARAM_VALUE to every peer once
  `announce_delay_us` has passed since `update` noticed the change, in table order, with the value
  held then, at most `burst` per call; a broadcast echo is its own change's announcement. PX4
  (5 ms): after each parameter_update every MAVLink instance sends each changed, not yet saved
  parameter 5 ms later, so the client that set a value hears it twice and every other one once.
  MAVSDK depends on the second: its parameter client gives a PARAM_VALUE to the subscriptions
  (the Failure plugin's watch on SYS_FAILURE_EN) only while none of its own requests is in flight,
  and the echo of its PARAM_SET is consumed by that request. ArduPilot (0): AP_Param's notify sends
  a changed value on every channel at once. A value changed and changed back before `update`
  looks is not announced (PX4 would send it again: it is unsaved). A value the flight code stores
  as a calibration (`note_quiet_change`) is not announced on the ardupilot profile: ArduPilot keeps
  its boot calibrations (GND_ABS_PRESS) without notifying, and a PARAM_VALUE arriving before
  MAVProxy starts its FTP download of the list makes it fetch the list item by item instead.
- Every other refusal also gets PARAM_ERROR to the requester when pymavlink's dialect has the
  message (common.xml: "for example failing to set a parameter because it does not exist"; the draft
  of mavlink-devguide PR #644: sent for any error, alongside PARAM_VALUE when the value is
  known), identifying the parameter the way the request did; and a STATUSTEXT with the reason
  for the user (PX4's "unknown param" practice; PARAM_ERROR carries no text). An unknown name
  gets no PARAM_VALUE: there is no value to report.
- A PARAM_SET that changes a parameter read only at start (`ParamDef.reboot_required`) is stored,
  echoed and announced like any other, and the requester also gets a STATUSTEXT (INFO) saying
  "NAME: applies at the next start" (`START_TIME_TEXT`), after the echo. Neither autopilot says
  anything (QGC shows its reboot dialog from the parameter metadata's rebootRequired, which
  component_metadata.py serves); a text is what MAVProxy and a script see. Only on a change: a set
  to the value held, as a GCS's retry is, says nothing again.
- `on_change(name, value)` runs after the echo, only when the stored value actually changed.
- target_system / target_component 0 mean broadcast (devguide: components answer their own id
  and MAV_COMP_ID_ALL, which QGC uses).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Callable, Hashable

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.service import BROADCAST, Partner, ProtocolServer, Send, statustext_messages
from slidequad_fc.params import INT32_MAX, INT32_MIN, ParamDef, ParamError, ParamKind, ParamStore

PARAM_INTERVAL_US = 2_000
PARAM_BURST = 10
HAS_PARAM_ERROR = hasattr(mavlink, "MAVLink_param_error_message")  # new in common.xml (mavlink PR #2344)
BYTEWISE = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
C_CAST = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
WIRE_TYPES = {ParamKind.FLOAT: mavlink.MAV_PARAM_TYPE_REAL32, ParamKind.INT32: mavlink.MAV_PARAM_TYPE_INT32}
_C_CAST_NUDGE = 0.01  # AP_Param::set_float's rounding_addition
_FLOAT32_DIGITS = 9  # enough significant digits to name any float32 exactly
START_TIME_TEXT = "{name}: applies at the next start"  # a reboot_required parameter changed (module notes)

OnChange = Callable[[str, float], None]


@dataclass
class _ListStream:
    target: Hashable
    next_index: int
    next_due_us: int


class ParamServer(ProtocolServer):
    """PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET for one component (see the module notes)."""

    def __init__(self, store: ParamStore, system_id: int, component_id: int, send: Send, *,
                 encoding: int = BYTEWISE, on_change: OnChange | None = None,
                 interval_us: int = PARAM_INTERVAL_US, burst: int = PARAM_BURST,
                 echo_broadcast: bool = True, announce_delay_us: int = 0):
        if encoding not in (BYTEWISE, C_CAST):
            raise ValueError(f"encoding {encoding!r} is neither PARAM_ENCODE_BYTEWISE nor PARAM_ENCODE_C_CAST")
        self.store = store
        self.encoding = encoding
        self.system_id = system_id
        self.component_id = component_id
        self._send = send
        self._on_change = on_change
        self.interval_us = interval_us
        self.burst = burst
        self._definitions = tuple(store)  # param_index -> definition
        self._names = tuple(definition.name for definition in self._definitions)
        self._streams: dict[Partner, _ListStream] = {}
        self.echo_broadcast = echo_broadcast
        self.announce_delay_us = announce_delay_us
        self._announced = store.values()  # each parameter's value as last announced (or first seen)
        self._seen_generation = store.generation
        self._unannounced: list[int] = []  # indices of changed parameters still to announce, ascending
        self._announce_due_us = 0

    # --- entry points --------------------------------------------------------------------------

    @property
    def listing(self) -> bool:
        """A list stream is under way (`update` has nothing to do otherwise)."""
        return bool(self._streams)

    def note_quiet_change(self, name: str) -> None:
        """`name` was changed by the vehicle itself and is not to be announced (module notes)."""
        self._announced[name] = self.store.values()[name]

    def update(self, now_us: int) -> None:
        """Announce the changes that are due, and send the list entries that are due, at most
        `burst` of each per call (and per stream)."""
        self._announce_changes(now_us)
        count = len(self._names)
        for partner, stream in list(self._streams.items()):
            stream.next_due_us = max(stream.next_due_us, now_us - (self.burst - 1) * self.interval_us)
            while stream.next_index < count and stream.next_due_us <= now_us:
                self._send(self._value_message(stream.next_index), stream.target)
                stream.next_index += 1
                stream.next_due_us += self.interval_us
            if stream.next_index >= count:
                del self._streams[partner]

    def _announce_changes(self, now_us: int) -> None:
        """Note the parameters changed since the last look; broadcast them when due (module notes)."""
        if self.store.generation != self._seen_generation:
            self._seen_generation = self.store.generation
            values = self.store.values()
            changed = [i for i, name in enumerate(self._names) if values[name] != self._announced[name]]
            self._announced = values
            if changed:
                if not self._unannounced:
                    self._announce_due_us = now_us + self.announce_delay_us
                self._unannounced = sorted({*self._unannounced, *changed})
        if self._unannounced and now_us >= self._announce_due_us:
            for index in self._unannounced[:self.burst]:
                self._send(self._value_message(index), BROADCAST)
            del self._unannounced[:self.burst]

    # --- handlers ------------------------------------------------------------------------------

    def _on_request_list(self, msg, partner: Partner, target, now_us: int) -> None:
        self._streams[partner] = _ListStream(target, 0, now_us)

    def _on_request_read(self, msg, partner: Partner, target, now_us: int) -> None:
        name = param_name(msg.param_id)
        if msg.param_index >= 0:  # by index; the id is ignored (common.xml PARAM_REQUEST_READ)
            if msg.param_index < len(self._names):
                self._send(self._value_message(msg.param_index), target)
            else:
                self._refuse(partner, target, name, msg.param_index, mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST,
                             f"No parameter index {msg.param_index}")
        elif name in self.store:
            self._send(self._value_message(self.store.index(name)), target)
        else:
            self._refuse(partner, target, name, -1, mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST,
                         f"Unknown parameter {name}")

    def _on_set(self, msg, partner: Partner, target, now_us: int) -> None:
        name = param_name(msg.param_id)
        if name not in self.store:
            self._refuse(partner, target, name, -1, mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST, f"Unknown parameter {name}")
            return
        index = self.store.index(name)
        definition = self._definitions[index]
        wire_type = WIRE_TYPES[definition.kind]
        if self.encoding == BYTEWISE and msg.param_type != wire_type:
            reason = f"{name}: PARAM_SET type {_type_name(msg.param_type)}, not {_type_name(wire_type)}"
            for message in statustext_messages(mavlink.MAV_SEVERITY_WARNING, reason):  # one: <= 50 chars
                self._send(message, target)
            return
        generation = self.store.generation
        echo_target = BROADCAST if self.echo_broadcast else target
        try:
            value = self.store.set(name, self._value_from_set(msg.param_value, definition))
        except ParamError as refusal:
            self._send(self._value_message(index), echo_target)  # the unchanged value
            self._refuse(partner, target, name, -1, mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE, str(refusal))
            return
        self._send(self._value_message(index), echo_target)
        if self.echo_broadcast:
            self._announced[name] = value  # every peer has just heard it
        if self.store.generation == generation:  # the value it had: nothing changed
            return
        if definition.reboot_required:
            for message in statustext_messages(mavlink.MAV_SEVERITY_INFO, START_TIME_TEXT.format(name=name)):
                self._send(message, target)
        if self._on_change is not None:
            self._on_change(name, value)

    def _value_from_set(self, wire: float, definition: ParamDef) -> float:
        """The number a PARAM_SET's param_value (of the parameter's type) stands for."""
        if definition.kind is ParamKind.FLOAT:
            return value_from_wire(wire, self.store, definition.name)
        if self.encoding == BYTEWISE:
            return float(int32_from_float_bytes(wire))
        return c_cast_to_int32(wire)

    # --- sending -------------------------------------------------------------------------------

    def _value_message(self, index: int) -> mavlink.MAVLink_param_value_message:
        definition = self._definitions[index]
        value = self.store.get(definition.name)
        if definition.kind is ParamKind.INT32 and self.encoding == BYTEWISE:
            value = int32_as_float_bytes(int(value))
        return mavlink.MAVLink_param_value_message(definition.name.encode("ascii"), value,
                                                   WIRE_TYPES[definition.kind], len(self._names), index)

    def _refuse(self, partner: Partner, target, name: str, index: int, error: int, reason: str) -> None:
        """Tell the requester a request failed: PARAM_ERROR for its software, STATUSTEXT for its user."""
        if HAS_PARAM_ERROR:
            self._send(mavlink.MAVLink_param_error_message(
                partner.system_id, partner.component_id, name.encode("ascii", "replace"), index, error), target)
        for message in statustext_messages(mavlink.MAV_SEVERITY_WARNING, reason):
            self._send(message, target)

    _HANDLERS = {"PARAM_REQUEST_LIST": _on_request_list, "PARAM_REQUEST_READ": _on_request_read,
                 "PARAM_SET": _on_set}
    MESSAGE_TYPES = frozenset(_HANDLERS)  # what the link should route here


def param_name(param_id: bytes | str) -> str:
    """A param_id as a name: char[16], NUL padded unless 16 long; pymavlink gives str, raw gives bytes."""
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", "replace")
    return param_id.split("\x00", 1)[0]


def value_from_wire(value: float, store: ParamStore, name: str) -> float:
    """The float64 a GCS means by the float32 `value` for parameter `name` (see the module notes).

    Non-finite values pass through for the store to refuse.
    """
    if not math.isfinite(value):
        return value
    wire = _float32_bits(value)
    definition = store.definition(name)
    for exact in (store.get(name), definition.min_value, definition.max_value):
        if _float32_bits(exact) == wire:
            return exact
    for digits in range(1, _FLOAT32_DIGITS + 1):
        candidate = float(f"{value:.{digits}g}")
        if _float32_bits(candidate) == wire:
            return candidate
    return value


def int32_as_float_bytes(value: int) -> float:
    """PARAM_ENCODE_BYTEWISE: the float whose four bytes are the int32 `value` (often a NaN)."""
    return struct.unpack("<f", struct.pack("<i", value))[0]


def int32_from_float_bytes(value: float) -> int:
    """PARAM_ENCODE_BYTEWISE: the int32 whose four bytes a received param_value holds."""
    return struct.unpack("<i", struct.pack("<f", value))[0]


def c_cast_to_int32(value: float) -> float:
    """PARAM_ENCODE_C_CAST: the whole number ArduPilot makes of `value` (module notes); non-finite
    values pass through for the store to refuse (ArduPilot ignores them)."""
    if not math.isfinite(value):
        return value
    nudged = value + (_C_CAST_NUDGE if value >= 0 else -_C_CAST_NUDGE)
    return float(math.trunc(min(max(nudged, INT32_MIN), INT32_MAX)))


def _type_name(param_type: int) -> str:
    entry = mavlink.enums["MAV_PARAM_TYPE"].get(param_type)
    return entry.name.removeprefix("MAV_PARAM_TYPE_") if entry is not None else str(param_type)


def _float32_bits(value: float) -> bytes | None:
    """The float32 encoding of `value`, None beyond float32's range (no GCS can have sent it)."""
    try:
        return struct.pack("<f", value)
    except OverflowError:
        return None
