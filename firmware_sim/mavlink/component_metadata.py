"""Component metadata: the vehicle describes its own parameters to a ground station (QGC).

The route QGC takes for this (its ComponentInformation manager, the MAVLink component
information protocol): on connect it asks for COMPONENT_METADATA (REQUEST_MESSAGE 397); the
message's uri names the general metadata file, an "mftp://" path read over MAVLink FTP (ftp.py);
that file lists one file per metadata type with its CRC32, and QGC downloads the parameter one
(type COMP_METADATA_TYPE_PARAMETER) and uses its descriptions, ranges, units and named values
for the parameter editor instead of its firmware plugin's bundled tables (CompInfoParam). It is
the only way a GCS learns what our own parameters mean: SQ_CTRL_MODE's control modes appear as
"Conventional", "Arm only" and "Combined" to choose from, the on/off switches as Disabled and
Enabled. MAVProxy and MAVSDK do not read it, and lose nothing.

The files are built once from the parameter table (they cannot change while the vehicle runs),
as compact JSON in the schema QGC reads (PX4 generates the same for its parameters): version 1,
"parameters": [{name, type, shortDesc, units, default, min, max, values, rebootRequired}], the type
"Float" or "Int32" as the parameter goes on the wire (REAL32, INT32; QGC's FactMetaData type names),
an Int32's numbers as integers, rebootRequired true for a parameter read only at start
(`ParamDef.reboot_required`; absent means false, as the schema's default and PX4's files have it:
QGC then tells the user a change needs a restart). The CRCs are zlib's CRC-32, PX4's too; QGC caches a file under it.
COMPONENT_METADATA itself is not in pymavlink 2.4.50's dialects (extensions.py has it).
"""

from __future__ import annotations

import json
import zlib
from enum import IntEnum

from firmware_sim.mavlink import extensions
from slidequad_fc.messages import ControlMode
from slidequad_fc.params import ParamDef, ParamKind, ParamStore

MAVLINK_MSG_ID_COMPONENT_METADATA = extensions.ComponentMetadata.id
COMP_METADATA_TYPE_PARAMETER = 1  # common.xml COMP_METADATA_TYPE
GENERAL_PATH = "metadata/general.json"
PARAMETERS_PATH = "metadata/parameters.json"
# parameters whose values name a choice (unit "enum"), and the flight code's enum naming them
ENUM_PARAMETERS: dict[str, type[IntEnum]] = {"SQ_CTRL_MODE": ControlMode}
_NOT_UNITS = {"enum", "bool", ""}
_TYPE_NAMES = {ParamKind.FLOAT: "Float", ParamKind.INT32: "Int32"}


def _mftp(path: str) -> str:
    return f"mftp://{path}"


def _parameter(definition: ParamDef) -> dict:
    number = int if definition.kind is ParamKind.INT32 else float
    entry = {"name": definition.name, "type": _TYPE_NAMES[definition.kind], "shortDesc": definition.description,
             "default": number(definition.default), "min": number(definition.min_value),
             "max": number(definition.max_value)}
    if definition.unit not in _NOT_UNITS:
        entry["units"] = definition.unit
    if definition.unit == "bool":
        entry["values"] = [{"value": 0, "description": "Disabled"}, {"value": 1, "description": "Enabled"}]
    if definition.reboot_required:
        entry["rebootRequired"] = True
    choices = ENUM_PARAMETERS.get(definition.name)
    if choices is not None:
        entry["values"] = [{"value": int(choice), "description": choice.name.replace("_", " ").capitalize()}
                           for choice in choices]
    return entry


def _json(document: dict) -> bytes:
    return json.dumps(document, separators=(",", ":")).encode("ascii")


class ComponentMetadata:
    """The metadata files of `store`'s parameters (`files`, for the FTP server) and the message naming them."""

    def __init__(self, store: ParamStore, firmware_version: str):
        parameters = _json({"version": 1, "parameters": [_parameter(d) for d in store]})
        general = _json({"version": 1, "vendorName": "slidequad", "modelName": "sliding-arm quadcopter (SITL)",
                         "firmwareVersion": firmware_version,
                         "metadataTypes": [{"type": COMP_METADATA_TYPE_PARAMETER, "uri": _mftp(PARAMETERS_PATH),
                                            "fileCrc": zlib.crc32(parameters)}]})
        self.files = {GENERAL_PATH: general, PARAMETERS_PATH: parameters}
        self._general_crc = zlib.crc32(general)

    def message(self, now_us: int) -> extensions.ComponentMetadata:
        return extensions.ComponentMetadata((now_us // 1000) & 0xFFFFFFFF, self._general_crc, _mftp(GENERAL_PATH))
