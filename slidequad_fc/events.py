"""What the flight code tells the outside world as it happens: typed events and their severity.

The commander queues these (its mission executor's among them) and the runtime hands them to
its listeners. They say what happened in the flight code's own terms; the link decides what a
ground station is sent for each (firmware_sim/mavlink/event_messages.py), so the flight code
knows nothing of MAVLink's message or severity numbering.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from slidequad_fc.messages import HomePosition


class Severity(IntEnum):
    """How much a status text matters, in increasing order."""

    INFO = 0
    NOTICE = 1
    WARNING = 2
    ERROR = 3
    CRITICAL = 4


@dataclass(frozen=True, slots=True)
class StatusText:
    """A line for the operator's screen."""

    severity: Severity
    text: str


@dataclass(frozen=True, slots=True)
class MissionItemReached:
    """The mission reached (completed) item `seq`: any item but DO_JUMP."""

    seq: int


@dataclass(frozen=True, slots=True)
class MissionCurrentChanged:
    """The item the mission rests on is now `seq`."""

    seq: int


@dataclass(frozen=True, slots=True)
class HomeChanged:
    """Home was set (at arming, on the first valid estimate, or by command)."""

    home: HomePosition


@dataclass(frozen=True, slots=True)
class Landed:
    """Touchdown after a flight."""


@dataclass(frozen=True, slots=True)
class Disarmed:
    """The commander disarmed, and why (the runtime stops the motors)."""

    reason: str


@dataclass(frozen=True, slots=True)
class ActuatorSet:
    """A DO_SET_ACTUATOR mission item: values (-1..1, NaN: unchanged) for actuators 1-6 of actuator
    set `index`; the board hands them to its outputs of the "actuator set" functions."""

    values: tuple[float, float, float, float, float, float]
    index: int


Event = StatusText | MissionItemReached | MissionCurrentChanged | HomeChanged | Landed | Disarmed | ActuatorSet
