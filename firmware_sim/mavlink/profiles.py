"""The identities the vehicle can present to a ground station, and everything that differs between them.

One table: HEARTBEAT.autopilot, how navigation states are encoded in custom_mode (and which
custom modes a GCS may ask for), how a mode change arrives, what NAV_TAKEOFF's altitude means,
whether mission item 0 is home, which parameter-encoding capability bit is declared, how a
parameter change is echoed and announced, and what
the modes are called in AVAILABLE_MODES (firmware_sim/mavlink/standard_modes.py).
A mode a profile cannot display truthfully is refused rather than shown as something else.

- px4 (default): QGC's full PX4 fly view and MAVSDK's native path. custom_mode =
  (sub_mode << 24) | (main_mode << 16): main AUTO (4) with its sub-modes (pymavlink px4_map),
  OFFBOARD 6, and the pilot modes POSCTL 3, ALTCTL 2, STABILIZED 7, ACRO 5.
- ardupilot: ArduCopter mode numbers (GUIDED 4 holds, takes off and flies external targets, AUTO 3,
  RTL 6, LAND 9, LOITER 5, POSHOLD 16, BRAKE 17, and the pilot modes STABILIZE 0 and ALT_HOLD 2),
  takeoff altitude relative to home, mission item 0 is home (MAVProxy / Mission Planner habits).
  Its other modes (ACRO, ...) are not built in, answered as ArduCopter answers a mode its build
  lacks.
- generic: MAV_AUTOPILOT_GENERIC with our own numbering (custom_mode = NavState + 1).

How a refusal is answered differs too: PX4 answers TEMPORARILY_REJECTED, ArduPilot FAILED, ours
DENIED; and a SET_MODE message gets a COMMAND_ACK from both autopilots (PX4 runs it as
DO_SET_MODE, 176; ArduPilot acknowledges it as command 11), none from ours. So does how a second
ground station is refused while another uploads a plan: PX4 MAV_MISSION_ERROR and its download
served, ArduPilot MAV_MISSION_DENIED for both (firmware_sim/mavlink/mission.py says why); and
whether MISSION_WRITE_PARTIAL_LIST is served (ArduPilot, ours) or ignored (PX4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping

from pymavlink.dialects.v20 import ardupilotmega
from pymavlink.dialects.v20 import common as mavlink

from slidequad_fc.modes import NavState
from slidequad_fc.plan_checks import ARDUPILOT_RULES, PX4_RULES, PlanRules

PX4_MAIN_AUTO = 4
PX4_PARAM_ANNOUNCE_DELAY_US = 5_000  # MavlinkParametersManager: changed parameters go out 5 ms after the update
PX4_MAIN_POSCTL = 3  # its sub modes: POSCTL 0, ORBIT 1
# PX4's (main mode, sub mode) of each state shown (px4_custom_mode.h); sub modes under AUTO and POSCTL
PX4_MODES = {NavState.TAKEOFF: (PX4_MAIN_AUTO, 2), NavState.HOLD: (PX4_MAIN_AUTO, 3),
             NavState.MISSION: (PX4_MAIN_AUTO, 4), NavState.RTL: (PX4_MAIN_AUTO, 5), NavState.LAND: (PX4_MAIN_AUTO, 6),
             NavState.OFFBOARD: (6, 0), NavState.POSCTL: (3, 0), NavState.ALTCTL: (2, 0),
             NavState.STABILIZED: (7, 0), NavState.ACRO: (5, 0), NavState.FOLLOW_TARGET: (PX4_MAIN_AUTO, 8),
             NavState.ORBIT: (PX4_MAIN_POSCTL, 1)}
ARDUCOPTER = {NavState.HOLD: 4, NavState.TAKEOFF: 4, NavState.MISSION: 3, NavState.RTL: 6, NavState.LAND: 9,
              NavState.LOITER: 5, NavState.POSHOLD: 16, NavState.BRAKE: 17, NavState.STABILIZE: 0,
              NavState.ALT_HOLD: 2}
ARDUCOPTER_REQUESTS = {4: NavState.HOLD, 3: NavState.MISSION, 6: NavState.RTL, 9: NavState.LAND,
                       5: NavState.LOITER, 16: NavState.POSHOLD, 17: NavState.BRAKE, 0: NavState.STABILIZE,
                       2: NavState.ALT_HOLD}
ARDUCOPTER_NAMES = {number: entry.name.removeprefix("COPTER_MODE_")  # ArduPilot's COPTER_MODE enum
                    for number, entry in ardupilotmega.enums["COPTER_MODE"].items()}
# PX4's names of these navigation states (QGC shows the same); the generic numbering names the
# others after the state
NAV_STATE_NAMES = {NavState.HOLD: "Hold", NavState.TAKEOFF: "Takeoff", NavState.MISSION: "Mission",
                   NavState.RTL: "Return", NavState.LAND: "Land", NavState.LOITER: "Loiter",
                   NavState.POSHOLD: "Position Hold", NavState.BRAKE: "Brake", NavState.OFFBOARD: "Offboard",
                   NavState.POSCTL: "Position", NavState.ALTCTL: "Altitude", NavState.STABILIZED: "Stabilized",
                   NavState.ACRO: "Acro", NavState.STABILIZE: "Stabilize", NavState.ALT_HOLD: "Altitude Hold",
                   NavState.FOLLOW_TARGET: "Follow Me", NavState.ORBIT: "Orbit"}


@dataclass(frozen=True)
class Profile:
    name: str
    autopilot: int
    custom_mode: Callable[[NavState], int]
    # custom_mode (from SET_MODE or DO_SET_MODE) -> NavState, or None: not a mode we can enter
    requested_state: Callable[[int], NavState | None]
    takeoff_altitude_is_amsl: bool
    item0_is_home: bool
    param_encoding_capability: int
    # custom_mode -> name of every mode shown or accepted, in the order AVAILABLE_MODES lists them
    mode_names: Mapping[int, str] = field(default_factory=dict)
    standard_modes: bool = True  # each mode declared as its MAV_STANDARD_MODE (PX4); False: NON_STANDARD (ArduPilot)
    refused_result: int = mavlink.MAV_RESULT_DENIED  # the MAV_RESULT of a command refused for the vehicle's state
    set_mode_ack_command: int | None = None  # the COMMAND_ACK.command answering a SET_MODE message (None: no ACK)
    # a second GCS while one uploads a plan (mission.py, "Two ground stations"): the MISSION_ACK its
    # MISSION_COUNT or item gets, and whether its download is served (from the stored plan) or refused so
    mission_busy_result: int = mavlink.MAV_MISSION_DENIED
    mission_download_during_upload: bool = True
    # MISSION_WRITE_PARTIAL_LIST served as ArduPilot serves it; False: ignored (PX4 has no handler)
    mission_partial_writes: bool = True
    # ArduCopter's mode rules in the flight code: external targets (SET_POSITION_TARGET_*,
    # SET_ATTITUDE_TARGET) are flown in the hold, shown as GUIDED, rather than kept for Offboard (PX4),
    # and a lost radio is its radio failsafe (FS_THR_ENABLE), not PX4's manual control loss
    arducopter_modes: bool = False
    # a command or mission item that sets a param the autopilot does not read is refused (PX4,
    # param_support.py); False: such params are ignored (ArduPilot)
    rejects_reserved_params: bool = False
    # how messages cross between links (forwarding.py: "px4" or "ardupilot"), and which links forward:
    # PX4's SITL links (`mavlink start -f`) or every link (ArduPilot routes between all its channels)
    forwarding: str = "px4"
    forward_on_every_link: bool = False
    # PX4 SITL's onboard links of each instance (payload and gimbal, sitl.py), and BATTERY_STATUS from
    # another component of this system taken as a battery of the vehicle's own (batteries.py)
    onboard_links: bool = False
    mavlink_batteries: bool = False
    # the parameter protocol (params.py, "Decisions"): a PARAM_SET's echo to every peer (ArduPilot,
    # the devguide) or on the requester's link only (PX4), and how long after a change, from any
    # source, the changed parameters are announced to every peer (PX4's parameter manager: 5 ms)
    param_set_echo_broadcast: bool = True
    param_announce_delay_us: int = 0
    # whether a value the flight code stores itself (a calibration: CAL_BARO0_OFF) is announced as
    # any change is (PX4's parameter manager) or kept quiet (ArduPilot's boot calibrations)
    announces_calibrations: bool = True
    # how fence and rally plans are judged: codes, vertex count reading, capacities (plan_checks.py)
    plan_rules: PlanRules = PX4_RULES

    def do_set_mode_state(self, param2: float, param3: float) -> NavState | None:
        """DO_SET_MODE: param1 base mode flags, param2 custom (or PX4 main) mode, param3 PX4 sub mode."""
        if not (math.isfinite(param2) and math.isfinite(param3)):
            return None
        if self.autopilot == mavlink.MAV_AUTOPILOT_PX4:
            return self.requested_state(_px4_custom(int(param2), int(param3)))
        return self.requested_state(int(param2))


def _px4_custom(main: int, sub: int) -> int:
    return (sub << 24) | (main << 16)


def _px4_requested(custom_mode: int) -> NavState | None:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main not in (PX4_MAIN_AUTO, PX4_MAIN_POSCTL):
        sub = 0  # PX4 reads a sub mode only under AUTO and POSCTL
    for state, code in PX4_MODES.items():
        if code == (main, sub):
            return state
    return None


def _generic_requested(custom_mode: int) -> NavState | None:
    try:
        return NavState(custom_mode - 1)
    except ValueError:
        return None


PROFILES = {
    "px4": Profile("px4", mavlink.MAV_AUTOPILOT_PX4,
                   lambda state: _px4_custom(*PX4_MODES[state]), _px4_requested,
                   takeoff_altitude_is_amsl=True, item0_is_home=False,
                   param_encoding_capability=mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
                   mode_names={_px4_custom(main, sub): NAV_STATE_NAMES[state]
                               for state, (main, sub) in PX4_MODES.items()},
                   refused_result=mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
                   set_mode_ack_command=mavlink.MAV_CMD_DO_SET_MODE,
                   mission_busy_result=mavlink.MAV_MISSION_ERROR, mission_partial_writes=False,
                   rejects_reserved_params=True,
                   onboard_links=True, mavlink_batteries=True,
                   param_set_echo_broadcast=False, param_announce_delay_us=PX4_PARAM_ANNOUNCE_DELAY_US),
    "ardupilot": Profile("ardupilot", mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                         lambda state: ARDUCOPTER[state], ARDUCOPTER_REQUESTS.get,
                         takeoff_altitude_is_amsl=False, item0_is_home=True,
                         param_encoding_capability=mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
                         mode_names={number: ARDUCOPTER_NAMES[number]
                                     for number in sorted({*ARDUCOPTER.values(), *ARDUCOPTER_REQUESTS})},
                         standard_modes=False, refused_result=mavlink.MAV_RESULT_FAILED,
                         set_mode_ack_command=mavlink.MAVLINK_MSG_ID_SET_MODE,
                         mission_download_during_upload=False, arducopter_modes=True,
                         forwarding="ardupilot", forward_on_every_link=True, announces_calibrations=False, plan_rules=ARDUPILOT_RULES),
    "generic": Profile("generic", mavlink.MAV_AUTOPILOT_GENERIC,
                       lambda state: int(state) + 1, _generic_requested,
                       takeoff_altitude_is_amsl=False, item0_is_home=False,
                       param_encoding_capability=mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
                       mode_names={int(state) + 1: NAV_STATE_NAMES.get(state, state.name.title())
                                   for state in NavState}),
}
