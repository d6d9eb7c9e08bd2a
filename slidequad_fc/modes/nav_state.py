"""The navigation states a mode can be, and the short refusal reasons a link words as its autopilot does."""

from __future__ import annotations

from enum import IntEnum


class NavState(IntEnum):
    """PX4's navigation states (and ArduCopter's holds); a profile maps each to its custom_mode."""

    HOLD = 0
    TAKEOFF = 1
    MISSION = 2
    LAND = 3
    RTL = 4
    LOITER = 5
    POSHOLD = 6
    BRAKE = 7
    OFFBOARD = 8
    POSCTL = 9
    ALTCTL = 10
    STABILIZED = 11
    ACRO = 12
    STABILIZE = 13  # ArduCopter's
    ALT_HOLD = 14
    FOLLOW_TARGET = 15
    ORBIT = 16


REQUIRES_POSITION = "requires position"
NO_MISSION = "no mission"
NO_HOME = "no home position"
