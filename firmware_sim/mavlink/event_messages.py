"""The flight code's events as the messages a ground station is told of them by.

StatusText -> STATUSTEXT (the flight code's Severity as MAV_SEVERITY), MissionItemReached ->
MISSION_ITEM_REACHED, MissionCurrentChanged -> MISSION_CURRENT, HomeChanged -> HOME_POSITION;
Landed and Disarmed send nothing of their own (HEARTBEAT and EXTENDED_SYS_STATE show them).
MISSION_CURRENT and HOME_POSITION are built by the same code as their streamed copies, so the
message an event causes and the next one streamed agree.
"""

from __future__ import annotations

from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.service import statustext_messages
from slidequad_fc.events import (Event, HomeChanged, MissionCurrentChanged, MissionItemReached, Severity,
                                 StatusText)

MAV_SEVERITY = {Severity.INFO: mavlink.MAV_SEVERITY_INFO, Severity.NOTICE: mavlink.MAV_SEVERITY_NOTICE,
                Severity.WARNING: mavlink.MAV_SEVERITY_WARNING, Severity.ERROR: mavlink.MAV_SEVERITY_ERROR,
                Severity.CRITICAL: mavlink.MAV_SEVERITY_CRITICAL}


class EventMessages:
    """`mission_current()`: MISSION_CURRENT as streamed; `home_position(now_us)`: HOME_POSITION."""

    def __init__(self, mission_current: Callable[[], object], home_position: Callable[[int], object]):
        self._mission_current = mission_current
        self._home_position = home_position

    def messages(self, event: Event, now_us: int) -> list:
        """The messages to broadcast for `event` (none for Landed and Disarmed)."""
        match event:
            case StatusText(severity, text):
                return statustext_messages(MAV_SEVERITY[severity], text)
            case MissionItemReached(seq):
                return [mavlink.MAVLink_mission_item_reached_message(seq)]
            case MissionCurrentChanged():
                return [self._mission_current()]
            case HomeChanged():
                return [self._home_position(now_us)]
        return []
