"""The flight code's protocol numbers against the MAVLink common dialect, by name.

slidequad_fc/mission_protocol.py writes MAVLink's mission-item numbering out so the flight code
needs no MAVLink library: every value there must be the number common.xml gives that name. The
flight code's own status enums (landed state, mission state, severity) have no MAVLink numbers;
the link's maps must send each as the MAVLink value of the same name.
"""

import ast
import pathlib
from enum import Enum

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.event_messages import MAV_SEVERITY
from firmware_sim.mavlink.mission import MAV_MISSION_STATE
from firmware_sim.mavlink.telemetry import MAV_LANDED_STATE
from slidequad_fc import mission_protocol
from slidequad_fc.events import Severity
from slidequad_fc.land_detector import LandedState
from slidequad_fc.mission_executor import MissionState

# flight-code enum -> (common.xml enum, the prefix its entries' names carry)
PROTOCOL_ENUMS = {
    mission_protocol.MissionCommand: ("MAV_CMD", "MAV_CMD_"),
    mission_protocol.MissionFrame: ("MAV_FRAME", "MAV_FRAME_"),
    mission_protocol.MissionResult: ("MAV_MISSION_RESULT", "MAV_MISSION_"),
    mission_protocol.MissionType: ("MAV_MISSION_TYPE", "MAV_MISSION_TYPE_"),
    mission_protocol.SpeedType: ("SPEED_TYPE", "SPEED_TYPE_"),
}
STATUS_MAPS = {
    LandedState: (MAV_LANDED_STATE, "MAV_LANDED_STATE", "MAV_LANDED_STATE_"),
    MissionState: (MAV_MISSION_STATE, "MISSION_STATE", "MISSION_STATE_"),
    Severity: (MAV_SEVERITY, "MAV_SEVERITY", "MAV_SEVERITY_"),
}
FLIGHT_CODE = pathlib.Path(mission_protocol.__file__).parent


def test_every_enum_of_mission_protocol_is_checked_here():
    defined = {value for value in vars(mission_protocol).values()
               if isinstance(value, type) and issubclass(value, Enum) and value.__module__ == mission_protocol.__name__}
    assert defined == set(PROTOCOL_ENUMS)


@pytest.mark.parametrize("enum", PROTOCOL_ENUMS, ids=lambda enum: enum.__name__)
def test_each_mission_protocol_value_is_common_xmls_number_for_its_name(enum):
    mavlink_enum, prefix = PROTOCOL_ENUMS[enum]
    entries = mavlink.enums[mavlink_enum]
    for member in enum:
        assert member.value in entries, f"{enum.__name__}.{member.name}: {member.value} not in {mavlink_enum}"
        assert entries[member.value].name == prefix + member.name


@pytest.mark.parametrize("enum", STATUS_MAPS, ids=lambda enum: enum.__name__)
def test_each_flight_code_status_is_sent_as_the_mavlink_value_of_its_name(enum):
    mapping, mavlink_enum, prefix = STATUS_MAPS[enum]
    assert set(mapping) == set(enum)
    for member, value in mapping.items():
        assert mavlink.enums[mavlink_enum][value].name == prefix + member.name


def test_the_flight_code_does_not_import_pymavlink():
    importers = []
    for path in sorted(FLIGHT_CODE.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = [alias.name for alias in node.names] if isinstance(node, ast.Import) \
                else [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            if any(name.split(".")[0] == "pymavlink" for name in names):
                importers.append(path.name)
    assert importers == []
