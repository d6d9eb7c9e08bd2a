"""The vehicle side of the MAVLink parameter microservice: list, read by name or index, write.

Same shape as the mission server (firmware_sim.mavlink.mission): no sockets or clocks of its own;
the link hands it each decoded message with the peer it came from (`handle`), calls `update` at
its own rate for the paced list stream while `listing`, and gives it a `send(message, target)`;
BROADCAST (None) means every peer. Its `now_us` is the vehicle's wall clock: the pacing protects
the GCS's link, which runs on wall time. The requester's ids are read from the message header. Spec: mavlink-devguide
services/parameter.md. QGC and MAVProxy re-send a PARAM_SET until the echoed PARAM_VALUE matches, and
read `param_count`/`param_index` once per session, so both stay fixed for the store's life.

Encoding. Every parameter is sent as MAV_PARAM_TYPE_REAL32, the one type that reads the same under
PARAM_ENCODE_BYTEWISE (PX4) and PARAM_ENCODE_C_CAST (ArduPilot). `param_count` is the table's
length and `param_index` the table order, both fixed for the life of the store (the protocol
requires an invariant table). PARAM_SET's `param_type` is ignored and `param_value` is read as the
number it is (ArduPilot does the same: the vehicle's own type decides); the echo is REAL32, so a
GCS that guessed another type learns ours.

float32 on the wire, float64 in the store. A value off the wire is taken as the float64 the GCS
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
- PARAM_SET, accepted or refused, is answered by a broadcast PARAM_VALUE with the value now held
  (devguide "Write Parameters": broadcast, and "even if the write operation fails ... the
  current/unchanged parameter value"; ArduPilot broadcasts too). GCSs retry until the echo matches.
- Every refusal also gets PARAM_ERROR to the requester when pymavlink's dialect has the message
  (common.xml: "for example failing to set a parameter because it does not exist"; the draft
  of mavlink-devguide PR #644: sent for any error, alongside PARAM_VALUE when the value is
  known), identifying the parameter the way the request did; and a STATUSTEXT with the reason
  for the user (PX4's "unknown param" practice; PARAM_ERROR carries no text). An unknown name
  gets no PARAM_VALUE: there is no value to report.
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
from slidequad_fc.params import ParamError, ParamStore

PARAM_INTERVAL_US = 2_000
PARAM_BURST = 10
HAS_PARAM_ERROR = hasattr(mavlink, "MAVLink_param_error_message")  # new in common.xml (mavlink PR #2344)
_REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
_FLOAT32_DIGITS = 9  # enough significant digits to name any float32 exactly

OnChange = Callable[[str, float], None]


@dataclass
class _ListStream:
    target: Hashable
    next_index: int
    next_due_us: int


class ParamServer(ProtocolServer):
    """PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET for one component (see the module notes)."""

    def __init__(self, store: ParamStore, system_id: int, component_id: int, send: Send, *,
                 on_change: OnChange | None = None, interval_us: int = PARAM_INTERVAL_US,
                 burst: int = PARAM_BURST):
        self.store = store
        self.system_id = system_id
        self.component_id = component_id
        self._send = send
        self._on_change = on_change
        self.interval_us = interval_us
        self.burst = burst
        self._names = tuple(definition.name for definition in store)  # param_index -> name
        self._streams: dict[Partner, _ListStream] = {}

    # --- entry points --------------------------------------------------------------------------

    @property
    def listing(self) -> bool:
        """A list stream is under way (`update` has nothing to do otherwise)."""
        return bool(self._streams)

    def update(self, now_us: int) -> None:
        """Send the list entries that are due, at most `burst` per stream per call."""
        count = len(self._names)
        for partner, stream in list(self._streams.items()):
            stream.next_due_us = max(stream.next_due_us, now_us - (self.burst - 1) * self.interval_us)
            while stream.next_index < count and stream.next_due_us <= now_us:
                self._send(self._value_message(stream.next_index), stream.target)
                stream.next_index += 1
                stream.next_due_us += self.interval_us
            if stream.next_index >= count:
                del self._streams[partner]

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
        generation = self.store.generation
        try:
            value = self.store.set(name, value_from_wire(msg.param_value, self.store, name))
        except ParamError as refusal:
            self._send(self._value_message(index), BROADCAST)  # the unchanged value
            self._refuse(partner, target, name, -1, mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE, str(refusal))
            return
        self._send(self._value_message(index), BROADCAST)
        if self._on_change is not None and self.store.generation != generation:
            self._on_change(name, value)

    # --- sending -------------------------------------------------------------------------------

    def _value_message(self, index: int) -> mavlink.MAVLink_param_value_message:
        name = self._names[index]
        return mavlink.MAVLink_param_value_message(name.encode("ascii"), self.store.get(name), _REAL32,
                                                   len(self._names), index)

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


def _float32_bits(value: float) -> bytes | None:
    """The float32 encoding of `value`, None beyond float32's range (no GCS can have sent it)."""
    try:
        return struct.pack("<f", value)
    except OverflowError:
        return None
