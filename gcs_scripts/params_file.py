"""Parameter files in the two text formats ground stations exchange, read and written.

- QGC `.params` (QGroundControl ParameterManager::writeParametersToStream and
  readParametersFromStream): `#` comment lines, then `sysid compid NAME VALUE TYPE`, tab
  separated (QGC splits on tabs only), TYPE a MAV_PARAM_TYPE (9 REAL32, 6 INT32).
- MAVProxy (pymavlink mavparm.MAVParmDict save/load): `NAME VALUE`, the name padded to 16; the
  loader drops `#` comments anywhere on a line, reads commas as spaces (Mission Planner's
  `NAME,VALUE`) and needs exactly two fields; a value may be hex (0x..).
A file is read as whichever format its first line has (5 fields or 2) and every line must agree.
Values are written as the shortest decimal with the value's float32 (what PARAM_VALUE carries),
so they read back to the same float32 and a typed 0.1 stays "0.1"; integer types as integers.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink  # the dialect only: mavutil picks MAVLink 1/2 at import

QGC, MAVPROXY = "qgc", "mavproxy"
MAVPROXY_SUFFIXES = (".parm", ".param")
NAME_MAX_CHARS = 16  # PARAM_VALUE param_id is char[16]
REAL32, REAL64 = mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_REAL64
_INTEGER_BITS = {mavlink.MAV_PARAM_TYPE_UINT8: (8, False), mavlink.MAV_PARAM_TYPE_INT8: (8, True),
                 mavlink.MAV_PARAM_TYPE_UINT16: (16, False), mavlink.MAV_PARAM_TYPE_INT16: (16, True),
                 mavlink.MAV_PARAM_TYPE_UINT32: (32, False), mavlink.MAV_PARAM_TYPE_INT32: (32, True),
                 mavlink.MAV_PARAM_TYPE_UINT64: (64, False), mavlink.MAV_PARAM_TYPE_INT64: (64, True)}
_INTEGER_RANGES = {kind: ((-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1))
                   for kind, (bits, signed) in _INTEGER_BITS.items()}
_TYPES = frozenset(_INTEGER_RANGES) | {REAL32, REAL64}
_FIELD_COUNTS = {5: QGC, 2: MAVPROXY}
_QGC_HEADER = ("# Onboard parameters for Vehicle {sysid}", "#", "# Vehicle-Id Component-Id Name Value Type")


class ParamsFileError(ValueError):
    """A parameter file (or values to be written) the format cannot hold; the message names the
    file, the line or parameter, and what was wrong."""


def read_params(path) -> dict[str, float]:
    """Name -> value from a QGC or MAVProxy parameter file, in file order."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as error:
        raise ParamsFileError(f"{path}: not UTF-8 text ({error.reason} at byte {error.start})") from None
    values: dict[str, float] = {}
    defined_on: dict[str, int] = {}
    first: tuple[int, list[str]] | None = None  # the line that fixed the format, and its fields
    for number, line in enumerate(text.splitlines(), start=1):
        fields = line.split("#", 1)[0].replace(",", " ").split()
        if not fields:
            continue
        try:
            if first is None:
                if len(fields) not in _FIELD_COUNTS:
                    raise ValueError(f"expected 5 fields (QGC: sysid compid name value type) or 2 "
                                     f"(MAVProxy: name value), got {len(fields)}")
                first = (number, fields)
            elif len(fields) != len(first[1]):
                raise ValueError(f"expected {len(first[1])} fields, as line {first[0]} "
                                 f"({_FIELD_COUNTS[len(first[1])]} format), got {len(fields)}")
            name, value = _qgc_line(fields, first[1]) if len(fields) == 5 else _mavproxy_line(fields)
            if name in values:
                raise ValueError(f"{name} already set on line {defined_on[name]}")
        except ValueError as error:
            raise ParamsFileError(f"{path}: line {number}: {error}") from None
        values[name], defined_on[name] = value, number
    return values


def write_params(path, values: dict[str, float], fmt: str | None = None, sysid: int = 1, compid: int = 1,
                 types: dict[str, int] | None = None) -> None:
    """Write `values` sorted by name, as QGC or MAVProxy do; `fmt` None: .parm/.param -> MAVProxy,
    anything else QGC. `types` gives a MAV_PARAM_TYPE per name (default REAL32)."""
    if fmt is None:
        fmt = MAVPROXY if Path(path).suffix.lower() in MAVPROXY_SUFFIXES else QGC
    if fmt not in (QGC, MAVPROXY):
        raise ParamsFileError(f"{path}: unknown parameter file format {fmt!r} (use {QGC!r} or {MAVPROXY!r})")
    for label, ident in (("sysid", sysid), ("compid", compid)):
        if not _is_int(ident) or not 1 <= ident <= 255:
            raise ParamsFileError(f"{path}: {label} {ident!r} is not a MAVLink id (1-255)")
    types = types or {}
    lines = [header.format(sysid=sysid) for header in _QGC_HEADER] if fmt == QGC else []
    for name in sorted(values):
        param_type = types.get(name, REAL32)
        try:
            _check_name(name)
            text = _value_text(values[name], param_type)
        except ValueError as error:
            raise ParamsFileError(f"{path}: {name!r}: {error}") from None
        lines.append(f"{sysid}\t{compid}\t{name}\t{text}\t{param_type}" if fmt == QGC else f"{name:<16} {text}")
    Path(path).write_text("\n".join(lines) + "\n", encoding="ascii")


def _qgc_line(fields: list[str], first: list[str]) -> tuple[str, float]:
    sysid, compid, name, value_text, type_text = fields
    for label, text in (("sysid", sysid), ("compid", compid), ("type", type_text)):
        if not _is_int_text(text):
            raise ValueError(f"field '{label}': expected an integer, got {text!r}")
    if (int(sysid), int(compid)) != (int(first[0]), int(first[1])):
        raise ValueError(f"parameters of component {sysid}:{compid} after {first[0]}:{first[1]}; "
                         "this tool reads one component's parameters per file")
    param_type = int(type_text)
    if param_type not in _TYPES:
        raise ValueError(f"field 'type': {param_type} is not a MAV_PARAM_TYPE")
    _check_name(name)
    value = _number(value_text)
    _value_text(value, param_type)  # the value must fit its type
    return name, value


def _mavproxy_line(fields: list[str]) -> tuple[str, float]:
    name, value_text = fields
    _check_name(name)
    if value_text.lower().startswith("0x"):  # mavparm reads hex too
        try:
            return name, float(int(value_text[2:], 16))
        except ValueError:
            raise ValueError(f"field 'value': {value_text!r} is not a hex number") from None
    return name, _number(value_text)


def _check_name(name: str) -> None:
    if not isinstance(name, str) or not 1 <= len(name) <= NAME_MAX_CHARS:
        raise ValueError(f"field 'name': {name!r} is not a parameter name (1-{NAME_MAX_CHARS} characters)")
    if not (name.isascii() and name.isprintable()) or any(c.isspace() or c in "#," for c in name):
        raise ValueError(f"field 'name': {name!r} is not a parameter name (printable ASCII, no spaces)")


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"field 'value': expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"field 'value': {text!r} is not a finite number")
    return value


def _value_text(value: float, param_type: int) -> str:
    """The text a value is written as, or ValueError when it does not fit `param_type`."""
    if param_type not in _TYPES:
        raise ValueError(f"type {param_type!r} is not a MAV_PARAM_TYPE")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"value {value!r} is not a finite number")
    if param_type in _INTEGER_RANGES:
        low, high = _INTEGER_RANGES[param_type]
        if value != int(value) or not low <= value <= high:
            raise ValueError(f"value {value!r} is not a {mavlink.enums['MAV_PARAM_TYPE'][param_type].name} "
                             f"(a whole number {low}..{high})")
        return str(int(value))
    if param_type == REAL64:
        return repr(float(value))
    return _real32_text(float(value))


def _real32_text(value: float) -> str:
    """The shortest decimal with the same float32 as `value` (9 significant digits name any float32)."""
    try:
        (single,) = struct.unpack("<f", struct.pack("<f", value))
    except OverflowError:
        raise ValueError(f"value {value!r} is outside the float32 range of REAL32") from None
    for digits in range(1, 9):
        shortest = float(f"{single:.{digits}g}")
        if struct.pack("<f", shortest) == struct.pack("<f", single):
            return repr(shortest)
    return repr(float(f"{single:.9g}"))


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_int_text(text: str) -> bool:
    try:
        int(text)
    except ValueError:
        return False
    return True
