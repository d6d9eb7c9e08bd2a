"""MAVLink standard modes: AVAILABLE_MODES (435) and CURRENT_MODE (436), development dialect.

The modes a ground station can list and choose from, so it needs no built-in table of ours:
newer QGC asks for AVAILABLE_MODES on connect (REQUEST_MESSAGE 435, param2 = mode index, one at
a time) and, when answered, shows the vehicle's list instead of its firmware plugin's.

The list is read from the active profile each time it is asked for (profiles.py: `mode_names`,
`custom_mode`, `requested_state`), so a mode added to a profile is listed without a change here.
Per mode, as PX4 fills them (src/lib/modes/standard_modes.hpp, streams/AVAILABLE_MODES.hpp):
- standard_mode: PX4's mapping of its navigation states, where we have them: AUTO_TAKEOFF ->
  TAKEOFF, AUTO_MISSION -> MISSION, AUTO_RTL -> SAFE_RECOVERY, AUTO_LAND -> LAND, and POSCTL ->
  POSITION_HOLD for our position hold (POSHOLD, listed by the generic numbering); Hold
  (AUTO_LOITER), and so our other holds (LOITER, BRAKE), is not a standard mode, and ALTCTL ->
  ALTITUDE_HOLD does not arise (no altitude-only mode), ORBIT -> ORBIT; Follow Me is not a
  standard mode. The ardupilot profile declares every mode
  NON_STANDARD, as ArduPilot does.
- mode_name: only for NON_STANDARD modes (a GCS names the standard ones itself), the profile's
  name (PX4's "Hold"; ArduCopter's "GUIDED", "AUTO", ...).
- properties: NOT_USER_SELECTABLE for a mode the vehicle shows but does not accept in a mode
  request (SET_MODE, DO_SET_MODE, DO_SET_STANDARD_MODE); none of our modes is ADVANCED.
mode_index counts from 1; index 0 asks for every mode, one message each; an index beyond the
list is no message (the request then fails). The list never changes while the vehicle runs, so
AVAILABLE_MODES_MONITOR, which announces changes, is never sent (PX4 sends it only after one).

MAV_CMD_DO_SET_STANDARD_MODE (262) enters the selectable mode declared as the standard mode asked
for, and answers as any mode request does; FAILED when no mode is (PX4), UNSUPPORTED under the
ardupilot profile (ArduPilot has no such command).

CURRENT_MODE goes out at every mode change and in the stream table at 0.5 Hz (the spec's
nominal rate). intended_custom_mode is the mode flown: no failsafe of ours overrides the user's
choice (PX4 reports its user intention there, which differs from the mode only in a failsafe).

The messages are MAVLink 2 only (ids above 255) and come from pymavlink's development dialect;
a client on the common dialect gets them as messages of an unknown id (pymavlink: UNKNOWN_435),
which it skips, so nothing changes for it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from pymavlink.dialects.v20 import development

from firmware_sim.mavlink.profiles import Profile
from slidequad_fc.modes import NavState

STANDARD_MODE = {NavState.TAKEOFF: development.MAV_STANDARD_MODE_TAKEOFF,
                 NavState.MISSION: development.MAV_STANDARD_MODE_MISSION,
                 NavState.RTL: development.MAV_STANDARD_MODE_SAFE_RECOVERY,
                 NavState.LAND: development.MAV_STANDARD_MODE_LAND,
                 NavState.POSHOLD: development.MAV_STANDARD_MODE_POSITION_HOLD,
                 NavState.POSCTL: development.MAV_STANDARD_MODE_POSITION_HOLD,
                 NavState.ALTCTL: development.MAV_STANDARD_MODE_ALTITUDE_HOLD,
                 NavState.ALT_HOLD: development.MAV_STANDARD_MODE_ALTITUDE_HOLD,
                 NavState.ORBIT: development.MAV_STANDARD_MODE_ORBIT}
NON_STANDARD = development.MAV_STANDARD_MODE_NON_STANDARD
CURRENT_MODE_ID = development.MAVLINK_MSG_ID_CURRENT_MODE
AVAILABLE_MODES_ID = development.MAVLINK_MSG_ID_AVAILABLE_MODES


@dataclass(frozen=True)
class Mode:
    """One entry of AVAILABLE_MODES."""

    custom_mode: int
    name: str
    state: NavState | None  # what the vehicle does in it (None: a name the profile neither shows nor accepts)
    standard_mode: int
    selectable: bool


class StandardModes:
    """The profile's modes as AVAILABLE_MODES, and CURRENT_MODE; `nav_state()` is the commander's."""

    def __init__(self, profile: Profile, nav_state: Callable[[], NavState]):
        self._profile = profile
        self._nav_state = nav_state
        self._announced: NavState | None = None

    def modes(self) -> list[Mode]:
        profile = self._profile
        shown = {}  # custom_mode -> the first state shown as it
        for state in NavState:
            try:
                shown.setdefault(profile.custom_mode(state), state)
            except KeyError:
                continue  # a state the profile has no number for: it refuses to enter it
        modes = []
        for custom_mode, name in profile.mode_names.items():
            requested = profile.requested_state(custom_mode)
            state = requested if requested is not None else shown.get(custom_mode)
            modes.append(Mode(custom_mode, name, state, self._standard_mode(state), requested is not None))
        return modes

    def standard_mode_state(self, standard_mode: int) -> NavState | None:
        """The state MAV_CMD_DO_SET_STANDARD_MODE asks for: the selectable mode declared as that
        standard mode (PX4's reverse mapping), else None (NON_STANDARD names no mode)."""
        if standard_mode == NON_STANDARD:
            return None
        return next((m.state for m in self.modes() if m.selectable and m.standard_mode == standard_mode), None)

    def available_modes(self, index: int) -> list | None:
        """AVAILABLE_MODES for mode `index` (from 1), or every mode for 0; None beyond the list."""
        modes = self.modes()
        if index == 0:
            return [self._available_mode(modes, i) for i in range(1, len(modes) + 1)]
        if 1 <= index <= len(modes):
            return [self._available_mode(modes, index)]
        return None

    def current_mode(self) -> development.MAVLink_current_mode_message:
        state = self._nav_state()
        custom_mode = self._profile.custom_mode(state)
        return development.MAVLink_current_mode_message(self._standard_mode(state), custom_mode, custom_mode)

    def current_mode_if_changed(self) -> development.MAVLink_current_mode_message | None:
        """CURRENT_MODE when the mode has changed since the last call (the first call counts as a change)."""
        state = self._nav_state()
        if state is self._announced:
            return None
        self._announced = state
        return self.current_mode()

    def _standard_mode(self, state: NavState | None) -> int:
        if not self._profile.standard_modes or state is None:
            return NON_STANDARD
        return STANDARD_MODE.get(state, NON_STANDARD)

    @staticmethod
    def _available_mode(modes: list[Mode], index: int) -> development.MAVLink_available_modes_message:
        mode = modes[index - 1]
        properties = 0 if mode.selectable else development.MAV_MODE_PROPERTY_NOT_USER_SELECTABLE
        name = mode.name.encode("ascii") if mode.standard_mode == NON_STANDARD else b""
        return development.MAVLink_available_modes_message(len(modes), index, mode.standard_mode, mode.custom_mode,
                                                           properties, name)
