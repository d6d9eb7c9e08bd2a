"""The emulator's EEPROM: parameters and mission plans kept across restarts in one JSON file.

What is kept: parameters whose value differs from the table default, by name (so a new default
in a new version reaches every vehicle that never changed it, and a renamed parameter cannot
land on another's index), every mission type's plan item by item with its current item, and the
MAVLink signing key with the last signing timestamp (as ArduPilot keeps them; docs/signing.md).
The file is readable by its owner only, since it may hold the key.

What loading promises: the vehicle always boots. A missing file is a fresh vehicle; an
unreadable or corrupt file, or one of another format version, is reported and ignored (defaults
stay); inside a readable file each parameter and each plan is judged alone, by the same rules a
GCS write meets (`ParamStore.set`, `check_stored_plan`), so a value now out of range, an unknown name or
a damaged plan is reported and skipped while the rest is restored. A plan is restored whole or
not at all. DO_JUMP targets are checked as if item 0 were flyable: the file does not know
whether item 0 is home, the mission server does. Fence and rally plans are judged by PX4's
rules, the stricter ones (a plan ArduPilot's rules accept that PX4's would not is dropped). A damaged signing section is reported and
leaves signing as the command line says.

Writing is atomic: the whole file goes to slidequad-state.json.tmp, is fsynced and replaces the
old one with os.replace, so a crash or a failed write leaves the previous file intact, never
half of one. A save rewrites every section; the sections not being saved are copied from the file
as they are (dropped if the file is unreadable, since they could not be restored anyway).

An INT32 parameter's value is written as a JSON integer (it is a whole number); reading, any
number is offered to the store, which refuses a fraction for it.

Float convention: JSON has no NaN or infinity, and mission params use NaN ("use the default")
whose sign and payload travel on the wire and enter the plan id. A finite float is a JSON number
(Python writes the shortest repr that reads back to the same double, -0.0 included); a
non-finite one is the string "0x" + the 16 hex digits of its IEEE 754 binary64 bit pattern,
big-endian (e.g. "0x7ff8000000000000" for the usual NaN), exact to the bit.
"""

from __future__ import annotations

import json
import math
import os
import struct
from dataclasses import dataclass, fields
from pathlib import Path

from slidequad_fc.mission_items import MissionItem, MissionStore
from slidequad_fc.mission_protocol import MissionType
from slidequad_fc.params import ParamDef, ParamError, ParamKind, ParamStore
from slidequad_fc.plan_checks import check_stored_plan

FILE_NAME = "slidequad-state.json"
FORMAT_NAME = "slidequad-state"
FORMAT_VERSION = 1

# Integer fields of an item and the range of their MISSION_ITEM_INT wire type: a value outside
# would only fail later, when a GCS downloads the plan and the message cannot be packed.
_INT_FIELDS = {"seq": (0, 0xFFFF), "frame": (0, 0xFF), "command": (0, 0xFFFF), "current": (0, 0xFF),
               "autocontinue": (0, 0xFF), "x": (-(1 << 31), (1 << 31) - 1), "y": (-(1 << 31), (1 << 31) - 1)}
_FLOAT_FIELDS = ("param1", "param2", "param3", "param4", "z")  # float32 on the wire
# A field added to MissionItem without a place here would be silently dropped from every save.
assert set(_INT_FIELDS) | set(_FLOAT_FIELDS) | {"mission_type"} == {f.name for f in fields(MissionItem)}


@dataclass(frozen=True)
class Rejected:
    """Something in the file that was not restored: what (a parameter name, "mission type 0",
    a section) and why."""

    what: str
    reason: str


@dataclass(frozen=True)
class SigningKeyRecord:
    """The stored signing key (32 bytes, never all zeros) and the last timestamp (10 us ticks since 2015)."""

    secret_key: bytes
    timestamp: int


@dataclass(frozen=True)
class LoadReport:
    """What `load` did. `file_error` set: nothing was read (the file is unusable); else what was
    restored and what was rejected. No file at all is a clean report with nothing restored."""

    params_restored: tuple[str, ...] = ()
    missions_restored: tuple[int, ...] = ()  # mission types whose plan was replaced
    rejected: tuple[Rejected, ...] = ()
    file_error: str | None = None

    @property
    def clean(self) -> bool:
        return self.file_error is None and not self.rejected


class VehicleStateFile:
    """`directory`/slidequad-state.json: load at boot, save after changes, wipe to factory defaults."""

    def __init__(self, directory: Path):
        self.directory = Path(directory)
        self.path = self.directory / FILE_NAME
        self._temp_path = self.directory / (FILE_NAME + ".tmp")

    def load(self, store: ParamStore, missions: MissionStore) -> LoadReport:
        """Restore what the file holds into `store` and `missions`; never raises for the file's content."""
        document, file_error = self._read()
        if document is None:
            return LoadReport(file_error=file_error)
        rejected: list[Rejected] = []
        params_restored = _restore_params(document.get("params", {}), store, rejected)
        missions_restored = _restore_missions(document.get("missions", {}), missions, rejected)
        return LoadReport(params_restored, missions_restored, tuple(rejected))

    def save_params(self, store: ParamStore) -> None:
        """Keep every value that differs from its default (raises OSError if the file cannot be written)."""
        params = {d.name: _encode_param(store.get(d.name), d) for d in store if store.get(d.name) != d.default}
        self._write(params=params)

    def save_mission(self, missions: MissionStore) -> None:
        """Keep the flight plan with its current item, and the geofence and rally points when there are
        any (raises OSError if the
        file cannot be written). Call it after set-current too if a reboot should resume there."""
        plans = {}
        for mission_type in missions.supported_types:
            if mission_type != MissionType.MISSION and not missions.mission(mission_type).items:
                continue  # no fence, no rally points: nothing to restore
            current_seq = missions.current_seq if mission_type == MissionType.MISSION else 0
            plans[str(mission_type)] = {"current_seq": current_seq,
                                        "items": [_encode_item(item) for item in missions.mission(mission_type).items]}
        self._write(missions=plans)

    def load_signing(self) -> tuple[SigningKeyRecord | None, str | None]:
        """The stored signing key, or None (no file, no key, or a damaged section: then also why)."""
        document, file_error = self._read()
        if document is None or "signing" not in document:
            return None, None
        saved = document["signing"]
        try:
            key = bytes.fromhex(saved["secret_key"])
            timestamp = _checked_int(saved["timestamp"], 0, (1 << 48) - 1, "timestamp")
            if len(key) != 32 or not any(key):
                raise ValueError("secret_key is not 32 bytes, not all zero")
        except (TypeError, KeyError, ValueError) as error:
            return None, f"signing section of {self.path} ignored: {error!r}"
        return SigningKeyRecord(key, timestamp), None

    def save_signing(self, secret_key: bytes | None, timestamp: int) -> None:
        """Keep the signing key and timestamp (None: forget the key; raises OSError if the file cannot be written)."""
        self._write(signing=None if secret_key is None else {"secret_key": secret_key.hex(), "timestamp": timestamp})

    def wipe(self) -> None:
        """Forget everything: the next boot gets defaults and no plan."""
        self.path.unlink(missing_ok=True)
        self._temp_path.unlink(missing_ok=True)

    # --- file access ---------------------------------------------------------------------------

    def _read(self) -> tuple[dict | None, str | None]:
        """The file's document, or None and why not (None, None: there is no file)."""
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return None, None
        except (OSError, UnicodeDecodeError) as error:
            return None, f"cannot read {self.path}: {error}"
        try:
            document = json.loads(text)
        except (ValueError, RecursionError) as error:  # RecursionError: absurdly deep nesting
            return None, f"{self.path} is not valid JSON: {error!r}"
        if not isinstance(document, dict) or document.get("format") != FORMAT_NAME:
            return None, f"{self.path} is not a {FORMAT_NAME} file"
        version = document.get("version")
        if version != FORMAT_VERSION:
            return None, f"{self.path} has format version {version!r}, this build reads {FORMAT_VERSION}"
        return document, None

    def _write(self, **sections) -> None:
        """Replace the given sections, keep the others as the file has them, write atomically."""
        document, _ = self._read()
        content = {"params": {}, "missions": {}, "signing": None}
        if document is not None:
            content.update({key: document[key] for key in content if key in document})
        content.update(sections)
        if content["signing"] is None:
            del content["signing"]
        text = json.dumps({"format": FORMAT_NAME, "version": FORMAT_VERSION, **content},
                          indent=1, sort_keys=True, allow_nan=False)
        self.directory.mkdir(parents=True, exist_ok=True)
        try:
            with open(os.open(self._temp_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600), "w",
                      encoding="utf-8") as temp:
                temp.write(text)
                temp.flush()
                os.fsync(temp.fileno())  # the data is on disk before the name points at it
            os.replace(self._temp_path, self.path)
        except BaseException:
            self._temp_path.unlink(missing_ok=True)
            raise


# --- restoring -----------------------------------------------------------------------------------

def _restore_params(saved, store: ParamStore, rejected: list[Rejected]) -> tuple[str, ...]:
    if not isinstance(saved, dict):
        rejected.append(Rejected("params", "not an object"))
        return ()
    restored = []
    for name, encoded in saved.items():
        try:
            store.set(name, _decode_float(encoded))
        except (ParamError, ValueError) as error:  # ParamError: unknown name, out of range, not finite
            rejected.append(Rejected(name, str(error)))
        else:
            restored.append(name)
    return tuple(restored)


def _restore_missions(saved, missions: MissionStore, rejected: list[Rejected]) -> tuple[int, ...]:
    if not isinstance(saved, dict):
        rejected.append(Rejected("missions", "not an object"))
        return ()
    restored = []
    for key, plan in saved.items():
        what = f"mission type {key}"
        try:
            mission_type = int(key)
            if not missions.supports(mission_type):
                raise ValueError("not supported by this vehicle")
            items, current_seq = _decode_plan(plan, mission_type)
            missions.replace(mission_type, items, current_seq)
        except ValueError as error:
            rejected.append(Rejected(what, str(error)))
        else:
            restored.append(mission_type)
    return tuple(restored)


def _decode_plan(plan, mission_type: int) -> tuple[list[MissionItem], int]:
    """A saved plan's items and current item, judged as an upload would be; ValueError if not."""
    if not isinstance(plan, dict) or not isinstance(plan.get("items"), list):
        raise ValueError("not a plan")
    items = [_decode_item(encoded, mission_type) for encoded in plan["items"]]
    verdict = check_stored_plan(mission_type, items)
    if not verdict.accepted:
        raise ValueError(verdict.reason)
    return items, _checked_int(plan.get("current_seq"), 0, 0xFFFF, "current_seq")


def _encode_item(item: MissionItem) -> dict:
    encoded = {name: getattr(item, name) for name in _INT_FIELDS}
    encoded.update({name: _encode_float(getattr(item, name)) for name in _FLOAT_FIELDS})
    return encoded


def _decode_item(encoded, mission_type: int) -> MissionItem:
    if not isinstance(encoded, dict):
        raise ValueError("an item is not an object")
    missing = (_INT_FIELDS.keys() | set(_FLOAT_FIELDS)) - encoded.keys()
    if missing:
        raise ValueError(f"an item lacks {', '.join(sorted(missing))}")
    values = {name: _checked_int(encoded[name], low, high, name) for name, (low, high) in _INT_FIELDS.items()}
    values.update({name: _checked_float32(_decode_float(encoded[name]), name) for name in _FLOAT_FIELDS})
    return MissionItem(mission_type=mission_type, **values)


def _checked_int(value, low: int, high: int, name: str) -> int:
    if type(value) is not int or not low <= value <= high:
        raise ValueError(f"{name} {value!r} is not an integer in [{low}, {high}]")
    return value


def _checked_float32(value: float, name: str) -> float:
    """`value` if a MISSION_ITEM_INT can carry it (NaN and infinities can; 1e300 cannot)."""
    try:
        struct.pack("<f", value)
    except OverflowError:
        raise ValueError(f"{name} {value!r} does not fit a float32") from None
    return value


# --- the float convention (module notes) ---------------------------------------------------------

def _encode_param(value: float, definition: ParamDef) -> int | float | str:
    return int(value) if definition.kind is ParamKind.INT32 else _encode_float(value)


def _encode_float(value: float) -> float | str:
    if math.isfinite(value):
        return value
    return "0x" + struct.pack(">d", value).hex()


def _decode_float(encoded) -> float:
    if type(encoded) in (int, float):  # not bool
        try:
            return float(encoded)
        except OverflowError:  # an integer literal beyond any double
            raise ValueError(f"{encoded!r} is out of range") from None
    if isinstance(encoded, str) and len(encoded) == 18 and encoded.startswith("0x"):
        return struct.unpack(">d", bytes.fromhex(encoded[2:]))[0]  # ValueError if not hex
    raise ValueError(f"{encoded!r} is not a number")
