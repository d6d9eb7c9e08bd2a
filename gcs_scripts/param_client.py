"""The parameter microservice from the ground station's side, over a `mission_client.connect` link.

What a vehicle does that this relies on (mavlink-devguide services/parameter.md): PARAM_REQUEST_LIST
streams one PARAM_VALUE per parameter, each with param_count and its param_index; a
PARAM_REQUEST_READ by name or index answers one PARAM_VALUE; a PARAM_SET is answered by a
PARAM_VALUE holding the value the vehicle now has (the old one when it refuses); an unknown name
gets no PARAM_VALUE at all, at most a PARAM_ERROR (common.xml, newer than the protocol). Only
messages from the targeted vehicle's autopilot component count: one link may carry several.

Every wait is bounded on this machine's clock and retried the way QGC and MAVProxy do (a lost
message is re-requested, a whole list is re-read only by its missing indices); failure is a
GcsError saying what was missing. pymavlink takes param_id as bytes and returns it as str.

Values are numbers of the type the vehicle reports (MAV_PARAM_TYPE): a REAL32 is the float as
received; an integer type (8, 16 or 32 bits) sits in the float field as the autopilot encodes it,
which the vehicle's HEARTBEAT tells, as MAVSDK and MAVProxy decide it: ArduPilot casts the value
to float (PARAM_ENCODE_C_CAST), every other autopilot (PX4) puts the integer's bytes there
(PARAM_ENCODE_BYTEWISE). A write needs the parameter's type (PX4 refuses any other, answering
nothing), so `set` reads it first unless the caller knows it; a whole number is required for an
integer type.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from gcs_scripts.gcs_clock import now_s
from gcs_scripts.mission_client import GcsError, mavlink

REQUEST_ATTEMPTS = 3       # per read or write, as QGC (kParamRequestReadRetryCount + 1)
LIST_QUIET_S = 0.5         # a list stream silent this long has ended or lost messages
LIST_STALLED_ROUNDS = 5    # re-request rounds in a row that bring no new index, then give up
LIST_BATCH = 20            # missing indices re-requested per round
NAME_MAX_CHARS = 16        # param_id is char[16]
_POLL_S = 0.1
BYTEWISE = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
C_CAST = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
# integer MAV_PARAM_TYPEs a PARAM_VALUE can carry, as struct formats (little-endian, as on the wire)
_INTEGER_FORMATS = {mavlink.MAV_PARAM_TYPE_UINT8: "B", mavlink.MAV_PARAM_TYPE_INT8: "b",
                    mavlink.MAV_PARAM_TYPE_UINT16: "H", mavlink.MAV_PARAM_TYPE_INT16: "h",
                    mavlink.MAV_PARAM_TYPE_UINT32: "I", mavlink.MAV_PARAM_TYPE_INT32: "i"}


@dataclass(frozen=True)
class ParamValue:
    """One parameter as the vehicle reported it."""

    name: str
    value: float  # an int for the integer types
    type: int   # MAV_PARAM_TYPE
    index: int  # param_index in the vehicle's table


class ParamRefused(GcsError):
    """The vehicle kept another value than the one a PARAM_SET asked for (e.g. out of range)."""

    def __init__(self, name: str, requested: float, held: float | None, reason: str):
        held_text = "" if held is None else f"; it holds {held:g}"
        super().__init__(f"vehicle refused {name} = {requested:g} ({reason}){held_text}")
        self.name, self.requested, self.held = name, requested, held


def fetch_all(master, timeout_s: float = 30.0) -> dict[str, ParamValue]:
    """Every parameter of the targeted autopilot, by name in index order: PARAM_REQUEST_LIST, then
    missing indices by PARAM_REQUEST_READ whenever the stream goes quiet."""
    deadline = now_s(master) + timeout_s
    encoding = param_encoding(master)
    received: dict[int, ParamValue] = {}
    count: int | None = None
    lists_sent, stalled_rounds, known_at_last_round = 1, 0, 0
    master.mav.param_request_list_send(master.target_system, master.target_component)
    last_heard = now_s(master)
    while count is None or len(received) < count:
        now = now_s(master)
        if now > deadline:
            raise GcsError(f"parameter list of vehicle {master.target_system} incomplete after {timeout_s:g} s: "
                           f"{len(received)} of {count if count is not None else '?'}")
        msg = master.recv_match(type="PARAM_VALUE", blocking=True, timeout=min(_POLL_S, deadline - now))
        if msg is not None and _from_autopilot(master, msg):
            if count is None:
                count = msg.param_count
            elif msg.param_count != count:
                raise GcsError(f"vehicle {master.target_system} changed param_count from {count} to "
                               f"{msg.param_count} during the list (the protocol requires a fixed table)")
            if 0 <= msg.param_index < count:  # 65535: an unsolicited change, not a list entry
                received[msg.param_index] = _param_value(msg, encoding)
            last_heard = now_s(master)
            continue
        if now_s(master) - last_heard < LIST_QUIET_S:
            continue
        if count is None:
            if lists_sent == REQUEST_ATTEMPTS:
                raise GcsError(f"no PARAM_VALUE from vehicle {master.target_system} after "
                               f"{REQUEST_ATTEMPTS} PARAM_REQUEST_LIST")
            master.mav.param_request_list_send(master.target_system, master.target_component)
            lists_sent += 1
        else:
            stalled_rounds = stalled_rounds + 1 if len(received) == known_at_last_round else 0
            missing = [index for index in range(count) if index not in received]
            if stalled_rounds == LIST_STALLED_ROUNDS:
                raise GcsError(f"vehicle {master.target_system} did not send parameter indices {missing[:10]}"
                               f"{' ...' if len(missing) > 10 else ''} ({len(missing)} missing) after "
                               f"{LIST_STALLED_ROUNDS} re-requests")
            known_at_last_round = len(received)
            for index in missing[:LIST_BATCH]:
                master.mav.param_request_read_send(master.target_system, master.target_component, b"", index)
        last_heard = now_s(master)
    return {p.name: p for p in sorted(received.values(), key=lambda p: p.index)}


def get(master, name: str, timeout_s: float = 3.0) -> ParamValue:
    """One parameter by name (PARAM_REQUEST_READ, up to REQUEST_ATTEMPTS times); GcsError if the
    vehicle does not know it (it then stays silent or sends PARAM_ERROR)."""
    param_id = _encode(name)
    for _ in range(REQUEST_ATTEMPTS):
        master.mav.param_request_read_send(master.target_system, master.target_component, param_id, -1)
        for msg in _answers(master, name, now_s(master) + timeout_s / REQUEST_ATTEMPTS):
            if msg.get_type() == "PARAM_ERROR":
                raise GcsError(f"vehicle {master.target_system} cannot read {name}: {_error_name(msg.error)}")
            return _param_value(msg, param_encoding(master))
    raise GcsError(f"no PARAM_VALUE for {name} from vehicle {master.target_system} after {REQUEST_ATTEMPTS} "
                   f"requests in {timeout_s:g} s (a name the vehicle does not have gets no answer)")


def set(master, name: str, value: float, timeout_s: float = 3.0,  # noqa: A001  (the protocol's verb)
        param_type: int | None = None) -> float:
    """Write `name` and return the value the vehicle now holds; ParamRefused when it kept another one.

    `param_type` is the MAV_PARAM_TYPE the vehicle reports for `name` (from a fetch); None: read
    it first. ValueError when `value` does not fit that type (a fraction for an integer type).
    An echo that differs may be a late answer to an earlier request, so a refusal is decided by
    PARAM_ERROR or, from a vehicle without it, by the end of the attempt's share of `timeout_s`."""
    param_id = _encode(name)
    if param_type is None:
        param_type = get(master, name, timeout_s).type
    encoding = param_encoding(master)
    wire = encode_value(value, param_type, encoding)
    wanted = decode_value(wire, param_type, encoding)
    for _ in range(REQUEST_ATTEMPTS):
        master.mav.param_set_send(master.target_system, master.target_component, param_id, wire, param_type)
        held, error = None, None
        for msg in _answers(master, name, now_s(master) + timeout_s / REQUEST_ATTEMPTS):
            if msg.get_type() == "PARAM_VALUE":
                held = decode_value(msg.param_value, msg.param_type, encoding)
                if _same_number(held, wanted):
                    return held
            elif msg.error == mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST:
                raise GcsError(f"vehicle {master.target_system} has no parameter {name}")
            else:
                error = _error_name(msg.error)
            if held is not None and error is not None:
                break
        if held is not None or error is not None:
            raise ParamRefused(name, value, held, error or "echoed another value")
    raise GcsError(f"no PARAM_VALUE echo for {name} from vehicle {master.target_system} after "
                   f"{REQUEST_ATTEMPTS} PARAM_SET in {timeout_s:g} s (a name the vehicle does not have gets no answer)")


def param_encoding(master, sysid: int | None = None) -> int:
    """How vehicle `sysid` (default: the target) puts integers in param_value, from its last
    HEARTBEAT (module notes): C_CAST for ArduPilot, else BYTEWISE."""
    state = master.sysid_state.get(master.target_system if sysid is None else sysid)
    autopilot = state.mav_autopilot if state is not None else None
    return C_CAST if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA else BYTEWISE


def encode_value(value: float, param_type: int, encoding: int) -> float:
    """The param_value carrying `value` as `param_type`; ValueError when it does not fit the type."""
    layout = _INTEGER_FORMATS.get(param_type)
    if layout is None:
        _float32(value)
        return float(value)
    type_name = mavlink.enums["MAV_PARAM_TYPE"][param_type].name
    if not (math.isfinite(value) and float(value).is_integer()):
        raise ValueError(f"{value!r} is not a whole number, as a {type_name} parameter needs")
    try:
        raw = struct.pack("<" + layout, int(value))
    except struct.error:
        raise ValueError(f"{value!r} is outside the range of {type_name}") from None
    if encoding == C_CAST:
        return float(int(value))
    return struct.unpack("<f", raw.ljust(4, b"\0"))[0]


def decode_value(param_value: float, param_type: int, encoding: int) -> float:
    """The number a received param_value of `param_type` stands for (an int for integer types)."""
    layout = _INTEGER_FORMATS.get(param_type)
    if layout is None:
        return float(param_value)
    if encoding == C_CAST:
        return int(param_value) if math.isfinite(param_value) and param_value.is_integer() else param_value
    raw = struct.pack("<f", param_value)[:struct.calcsize(layout)]
    return struct.unpack("<" + layout, raw)[0]


def _answers(master, name: str, deadline: float):
    """PARAM_VALUE and PARAM_ERROR about `name` from the targeted autopilot, until `deadline`."""
    while (remaining := deadline - now_s(master)) > 0:
        msg = master.recv_match(type=["PARAM_VALUE", "PARAM_ERROR"], blocking=True, timeout=min(_POLL_S, remaining))
        if msg is not None and _from_autopilot(master, msg) and param_name(msg.param_id) == name:
            yield msg


def _from_autopilot(master, msg) -> bool:
    return msg.get_srcSystem() == master.target_system and msg.get_srcComponent() == master.target_component


def _param_value(msg, encoding: int) -> ParamValue:
    return ParamValue(param_name(msg.param_id), decode_value(msg.param_value, msg.param_type, encoding),
                      msg.param_type, msg.param_index)


def param_name(param_id: str | bytes) -> str:
    """A received param_id as a name: char[16], NUL padded unless all 16 are used."""
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", "replace")
    return param_id.split("\x00", 1)[0]


def _encode(name: str) -> bytes:
    if not (isinstance(name, str) and name.isascii() and 1 <= len(name) <= NAME_MAX_CHARS):
        raise ValueError(f"{name!r} is not a parameter name (1-{NAME_MAX_CHARS} ASCII characters)")
    return name.encode("ascii")


def _same_number(held: float, wanted: float) -> bool:
    """Equal as the wire tells numbers apart: integers by value, floats by their float32."""
    if isinstance(held, int) and isinstance(wanted, int):
        return held == wanted
    return _float32(held) == _float32(wanted)


def _float32(value: float) -> bytes:
    """`value` as a PARAM_SET carries it; ValueError beyond float32's range."""
    try:
        return struct.pack("<f", value)
    except OverflowError:
        raise ValueError(f"{value!r} is outside the float32 range of a parameter") from None


def _error_name(error: int) -> str:
    entry = mavlink.enums["MAV_PARAM_ERROR"].get(error)
    return entry.name if entry is not None else f"MAV_PARAM_ERROR {error}"
