"""The command microservice: exactly one COMMAND_ACK for every COMMAND_LONG / COMMAND_INT.

The ACK goes to the sender (target_system/target_component = its ids: MAVSDK drops ACKs
addressed to anyone else), with ACCEPTED, DENIED (+ a STATUSTEXT saying why), FAILED,
UNSUPPORTED (at once, for anything we do not implement) or COMMAND_UNSUPPORTED_MAV_FRAME.
REQUEST_MESSAGE answers ACCEPTED and sends the message straight after, as QGC needs both.
Also here: SET_MODE (#11; no ACK by definition, but PX4 and ArduPilot send one, see profiles) and
REQUEST_DATA_STREAM (#66).

The flight commands answer as the profile's autopilot does (section "autopilot semantics"):
PX4 takes NAV_TAKEOFF, LAND, RTL and DO_REPOSITION on the ground as mode changes, refuses with
TEMPORARILY_REJECTED and "Switching to <mode> is currently not available", accepts any
DO_CHANGE_SPEED; ArduCopter takes off only armed on the ground in GUIDED (or LOITER / POSHOLD,
staying in them) and refuses a mode with FAILED and "Mode change to <MODE> failed: <reason>".

The handler is given exactly what it acts on and reads (the commander, arming through the
firmware, the profile, command positions, the stream tables, the messages a request may ask for,
a STATUSTEXT sender and the mission server's set-current), not the vehicle that assembles them.
"""

from __future__ import annotations

import math
from typing import Callable, Hashable

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.command_position import GLOBAL_INT_FRAMES, RELATIVE_INT_FRAMES, CommandPositions
from firmware_sim.mavlink.extensions import ProtocolVersion
from firmware_sim.mavlink.param_support import unsupported_command_param
from firmware_sim.mavlink.profiles import Profile
from firmware_sim.mavlink.service import BROADCAST, Send
from firmware_sim.mavlink.streams import DATA_STREAM_GROUPS, StreamTable
from firmware_sim.sim.fault_injection import Outcome, Unit
from firmware_sim.sim.sensors import Injected
from slidequad_fc.commander import Commander, CommandResult
from slidequad_fc.modes import NO_MISSION, REQUIRES_POSITION, NavState
from slidequad_fc.geodesy import GeodeticPoint
from slidequad_fc.mission_items import ACTUATOR_SET_INT_SCALE
from slidequad_fc.params import INT32_MAX

# common.xml MAV_RESULT 9 (2023); pymavlink 2.4.50's dialect predates it, the number is the spec's
MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME = getattr(mavlink, "MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME", 9)
# COMPONENT_ARM_DISARM param2: arm/disarm whatever the checks say (MAVLink's; ArduPilot's arming one)
FORCE_MAGIC = {21196, 2989}
PX4, ARDUPILOT = mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
# the modes in which ArduCopter's GUIDED speed and takeoff commands act (shown as GUIDED or AUTO)
ARDUCOPTER_GUIDED = frozenset({NavState.HOLD, NavState.TAKEOFF})
ARDUCOPTER_USER_TAKEOFF_HOLDS = frozenset({NavState.LOITER, NavState.POSHOLD})
# the modes whose allows_arming is false (AUTO: AUTO_OPTIONS' allow-arming bit is off by default)
ARDUCOPTER_NOT_ARMABLE = frozenset({NavState.MISSION, NavState.LAND, NavState.RTL, NavState.BRAKE})

# MAV_CMD_INJECT_FAILURE's FAILURE_UNIT and FAILURE_TYPE numbers this board has a name for
FAILURE_UNITS = {mavlink.FAILURE_UNIT_SENSOR_GYRO: Unit.GYRO, mavlink.FAILURE_UNIT_SENSOR_ACCEL: Unit.ACCEL,
                 mavlink.FAILURE_UNIT_SENSOR_MAG: Unit.MAG, mavlink.FAILURE_UNIT_SENSOR_BARO: Unit.BARO,
                 mavlink.FAILURE_UNIT_SENSOR_GPS: Unit.GPS, mavlink.FAILURE_UNIT_SYSTEM_MOTOR: Unit.MOTOR,
                 mavlink.FAILURE_UNIT_SYSTEM_SERVO: Unit.ARM_SERVO}
# common.xml FAILURE_TYPE 8; pymavlink 2.4.50's dialect predates it, the number is the spec's
FAILURE_TYPE_DRIFT = getattr(mavlink, "FAILURE_TYPE_DRIFT", 8)
FAILURE_TYPES = {mavlink.FAILURE_TYPE_OK: Injected.OK, mavlink.FAILURE_TYPE_OFF: Injected.OFF,
                 mavlink.FAILURE_TYPE_STUCK: Injected.STUCK, mavlink.FAILURE_TYPE_GARBAGE: Injected.GARBAGE,
                 mavlink.FAILURE_TYPE_WRONG: Injected.WRONG, FAILURE_TYPE_DRIFT: Injected.DRIFT}
INJECTION_RESULTS = {Outcome.ACCEPTED: mavlink.MAV_RESULT_ACCEPTED, Outcome.DISABLED: mavlink.MAV_RESULT_DENIED,
                     Outcome.UNSUPPORTED: mavlink.MAV_RESULT_UNSUPPORTED}

Arming = Callable[..., CommandResult]  # (now_us, force=False): the firmware's arm or disarm
StatusTextSender = Callable[[int, str, Hashable], None]  # (MAV_SEVERITY, text, target)


class CommandHandler:
    """Decodes commands and mode requests and carries them out on the commander.

    `arm` / `disarm`: the firmware's (they go through the commander and reset the controllers);
    `streams_for(peer)`: the stream table of the peer's endpoint; `message_for_request(msg_id,
    now_us, params)`: what REQUEST_MESSAGE sends (params: its param2 on; None: unsupported);
    `set_current_item(seq)`: the mission server's set-current (False: no such item);
    `standard_mode_state(standard_mode)`: the state DO_SET_STANDARD_MODE enters (None: no such mode);
    `preflight_failures(now_us)`: what would block arming now, in the texts arming refuses with;
    `inject_failure(unit, failure, instance)`: the firmware's failure injection (unit or failure
    None: one the board has no name for), answering a `fault_injection.Outcome`;
    `set_actuators(values, index)`: DO_SET_ACTUATOR's six values (NaN unchanged) for actuator set `index`.
    """

    MESSAGE_TYPES = ("COMMAND_LONG", "COMMAND_INT", "SET_MODE", "REQUEST_DATA_STREAM")

    def __init__(self, system_id: int, component_id: int, send: Send, *, commander: Commander, arm: Arming,
                 disarm: Arming, profile: Profile, positions: CommandPositions,
                 streams_for: Callable[[Hashable], StreamTable], message_for_request: Callable[..., object],
                 status_text: StatusTextSender, set_current_item: Callable[[int], bool],
                 standard_mode_state: Callable[[int], NavState | None],
                 preflight_failures: Callable[[int], tuple[str, ...]],
                 inject_failure: Callable[[Unit | None, Injected | None, int], Outcome],
                 set_actuators: Callable[[tuple[float, ...], int], None]):
        self.system_id, self.component_id = system_id, component_id
        self._send = send
        self._commander = commander
        self._arm, self._disarm = arm, disarm
        self._profile = profile
        self._positions = positions
        self._streams_for = streams_for
        self._message_for_request = message_for_request
        self._status_text = status_text
        self._set_current_item = set_current_item
        self._standard_mode_state = standard_mode_state
        self._preflight_failures = preflight_failures
        self._inject_failure = inject_failure
        self._set_actuators = set_actuators

    # ------------------------------------------------------------------ entry
    def handle(self, msg, target, now_us: int) -> None:
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if self._for_us(msg.target_system, msg.target_component):
                self._command(msg, kind == "COMMAND_INT", target, now_us)
        elif kind == "SET_MODE":
            if msg.target_system in (0, self.system_id):
                self._set_mode(msg, target, now_us)
        elif kind == "REQUEST_DATA_STREAM":
            if self._for_us(msg.target_system, msg.target_component):
                self._request_data_stream(msg, target)

    def _for_us(self, system: int, component: int) -> bool:
        return system in (0, self.system_id) and component in (0, self.component_id)

    def _command(self, msg, is_int: bool, target, now_us: int) -> None:
        params = [msg.param1, msg.param2, msg.param3, msg.param4]
        if is_int:
            params += [msg.x, msg.y, msg.z]
            frame = msg.frame
        else:
            params += [msg.param5, msg.param6, msg.param7]
            frame = None
        handler = self._HANDLERS.get(msg.command)
        if self._profile.rejects_reserved_params and unsupported_command_param(msg.command, params, is_int):
            result = mavlink.MAV_RESULT_DENIED  # PX4 at its MAVLink boundary, silently (param_support.py)
            follow_up = None
        elif handler is None:
            result = mavlink.MAV_RESULT_UNSUPPORTED
            follow_up = None
        else:
            result, follow_up = handler(self, params, frame, is_int, target, now_us)
        self._send(mavlink.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                       msg.get_srcComponent()), target)
        if follow_up is not None:
            follow_up()

    def _result(self, outcome: CommandResult, target, refused: int = mavlink.MAV_RESULT_DENIED,
                severity: int = mavlink.MAV_SEVERITY_WARNING):
        if outcome.accepted:
            return mavlink.MAV_RESULT_ACCEPTED, None
        return refused, lambda: self._status_text(severity, outcome.reason, target)

    # ------------------------------------------------------------------ commands
    def _request_message(self, p, frame, is_int, target, now_us):
        msg_id = int(p[0]) if math.isfinite(p[0]) else -1
        if msg_id == mavlink.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            return self._get_message_interval([p[1]], frame, is_int, target, now_us)
        message = self._message_for_request(msg_id, now_us, p[1:])  # with the message-specific params
        if message is None:
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        return mavlink.MAV_RESULT_ACCEPTED, lambda: self._send_all(message, target)

    def _send_all(self, message, target) -> None:
        for m in message if isinstance(message, list) else [message]:
            self._send(m, target)

    def _get_home_position(self, p, frame, is_int, target, now_us):
        return self._request_message([mavlink.MAVLINK_MSG_ID_HOME_POSITION], frame, is_int, target, now_us)

    def _request_autopilot_capabilities(self, p, frame, is_int, target, now_us):
        return self._request_message([mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION], frame, is_int, target, now_us)

    def _run_prearm_checks(self, p, frame, is_int, target, now_us):
        """QGC's "check now": ACCEPTED, then each failing check's text, as PX4's forced health report
        sends them (nothing when the vehicle is ready to arm)."""
        failures = self._preflight_failures(now_us)

        def report() -> None:
            for text in failures:
                self._status_text(mavlink.MAV_SEVERITY_CRITICAL, text, target)
        return mavlink.MAV_RESULT_ACCEPTED, report

    def _request_protocol_version(self, p, frame, is_int, target, now_us):
        return self._request_message([ProtocolVersion.id], frame, is_int, target, now_us)

    def _set_message_interval(self, p, frame, is_int, target, now_us):
        if not (math.isfinite(p[0]) and math.isfinite(p[1])):
            return mavlink.MAV_RESULT_DENIED, None
        ok = self._streams_for(target).set_interval(int(p[0]), p[1])
        return (mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_UNSUPPORTED), None

    def _get_message_interval(self, p, frame, is_int, target, now_us):
        if not math.isfinite(p[0]):
            return mavlink.MAV_RESULT_DENIED, None
        msg_id = int(p[0])
        interval = self._streams_for(target).interval_us(msg_id)
        reply = mavlink.MAVLink_message_interval_message(msg_id, interval if interval > 0 else -1)
        return mavlink.MAV_RESULT_ACCEPTED, lambda: self._send(reply, target)

    def _arm_disarm(self, p, frame, is_int, target, now_us):
        force = math.isfinite(p[1]) and int(p[1]) in FORCE_MAGIC
        commander = self._commander
        if (p[0] == 1.0 and not force and not commander.armed and self._profile.autopilot == ARDUPILOT
                and commander.nav_state in ARDUCOPTER_NOT_ARMABLE):  # AP_Arming_Copter's mode check
            name = self._profile.mode_names[self._profile.custom_mode(commander.nav_state)]
            return mavlink.MAV_RESULT_FAILED, lambda: self._status_text(
                mavlink.MAV_SEVERITY_CRITICAL, f"Arm: {name} mode not armable", target)
        if p[0] == 1.0:
            outcome = self._arm(now_us, force=force)
        elif p[0] == 0.0:
            outcome = self._disarm(now_us, force=force)
        else:
            return mavlink.MAV_RESULT_DENIED, None
        # both autopilots say why arming failed as CRITICAL (mavlink_log_critical, "PreArm:" texts)
        severity = (mavlink.MAV_SEVERITY_CRITICAL if self._profile.autopilot in (PX4, ARDUPILOT)
                    else mavlink.MAV_SEVERITY_WARNING)
        return self._result(outcome, target, self._profile.refused_result, severity)

    # ------------------------------------------------------------------ autopilot semantics
    def _do_set_mode(self, p, frame, is_int, target, now_us):
        if self._profile.autopilot == ARDUPILOT and not _has_custom_flag(p[0]):
            return mavlink.MAV_RESULT_UNSUPPORTED, None  # ArduPilot: base modes without the custom flag
        state = self._profile.do_set_mode_state(p[1], p[2])
        if state is None:
            return self._unknown_mode(p[1], target)
        return self._select(state, target, now_us)

    def _do_set_standard_mode(self, p, frame, is_int, target, now_us):
        if not self._profile.standard_modes:  # ArduPilot has no such command
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        state = self._standard_mode_state(int(p[0])) if math.isfinite(p[0]) else None
        if state is None:  # no mode of this vehicle is that standard mode (PX4: FAILED)
            return mavlink.MAV_RESULT_FAILED, None
        return self._select(state, target, now_us)

    def _set_mode(self, msg, target, now_us: int) -> None:
        """SET_MODE: as DO_SET_MODE, with the ACK the profile's autopilot sends for it (if any)."""
        profile = self._profile
        state = profile.requested_state(msg.custom_mode)
        if profile.autopilot == ARDUPILOT and not _has_custom_flag(msg.base_mode):
            result, follow_up = mavlink.MAV_RESULT_UNSUPPORTED, None
        elif state is None:
            result, follow_up = self._unknown_mode(msg.custom_mode, target)
        else:
            result, follow_up = self._select(state, target, now_us)
        if profile.set_mode_ack_command is not None:
            self._send(mavlink.MAVLink_command_ack_message(profile.set_mode_ack_command, result, 0, 0,
                                                           msg.get_srcSystem(), msg.get_srcComponent()), target)
        if follow_up is not None:
            follow_up()

    def select_custom_mode(self, now_us: int, custom_mode: int) -> None:
        """A mode asked for by the pilot's mode switch (ArduPilot's FLTMODE channel): as SET_MODE,
        with no ACK, the refusal's text to every peer."""
        state = self._profile.requested_state(custom_mode)
        _, follow_up = (self._unknown_mode(custom_mode, BROADCAST) if state is None
                        else self._select(state, BROADCAST, now_us))
        if follow_up is not None:
            follow_up()

    def _unknown_mode(self, number: float, target):
        if self._profile.autopilot == ARDUPILOT:  # what ArduCopter says of a mode its build lacks
            return mavlink.MAV_RESULT_FAILED, lambda: self._status_text(
                mavlink.MAV_SEVERITY_WARNING, f"No such mode {int(number)}", target)
        return mavlink.MAV_RESULT_UNSUPPORTED, lambda: self._status_text(
            mavlink.MAV_SEVERITY_WARNING, "Mode not supported", target)

    def _select(self, state: NavState, target, now_us: int):
        """A mode request; the mode already shown is no change (both autopilots answer it at once)."""
        profile = self._profile
        if profile.custom_mode(self._commander.nav_state) == profile.custom_mode(state):
            return mavlink.MAV_RESULT_ACCEPTED, None
        return self._mode_result(state, self._commander.set_nav_mode(state, now_us), target)

    def _mode_result(self, state: NavState, outcome: CommandResult, target):
        """The answer to a mode change `outcome` (into `state`), worded as the profile's autopilot words it."""
        if outcome.accepted:
            return mavlink.MAV_RESULT_ACCEPTED, None
        name = self._profile.mode_names.get(self._profile.custom_mode(state), state.name)
        autopilot = self._profile.autopilot
        if autopilot == PX4:  # commander's printRejectMode
            severity, text = mavlink.MAV_SEVERITY_CRITICAL, f"Switching to {name} is currently not available"
        elif autopilot == ARDUPILOT:  # Copter::mode_change_failed; AUTO's and RTL's init refuse the rest
            why = outcome.reason if outcome.reason == REQUIRES_POSITION else "init failed"
            severity, text = mavlink.MAV_SEVERITY_WARNING, f"Mode change to {name} failed: {why}"
        else:
            severity, text = mavlink.MAV_SEVERITY_WARNING, f"{name} denied: {outcome.reason}"
        return self._profile.refused_result, lambda: self._status_text(severity, text, target)

    def _info_if_accepted(self, answer, text: str, target):
        """PX4 says what an accepted LAND or RTL command does."""
        if answer[0] != mavlink.MAV_RESULT_ACCEPTED or self._profile.autopilot != PX4:
            return answer
        return answer[0], lambda: self._status_text(mavlink.MAV_SEVERITY_INFO, text, target)

    def _takeoff(self, p, frame, is_int, target, now_us):
        commander = self._commander
        altitude = p[6]
        if math.isfinite(altitude) and self._profile.takeoff_altitude_is_amsl:
            altitude -= self._positions.home_alt_m()
        altitude = altitude if math.isfinite(altitude) else math.nan
        if self._profile.autopilot == ARDUPILOT:
            if is_int and frame not in RELATIVE_INT_FRAMES:
                return mavlink.MAV_RESULT_DENIED, None
            # Mode::do_user_takeoff: armed, on the ground, in a mode with a user takeoff (GUIDED, and
            # LOITER and POSHOLD, which climb without leaving the mode), upwards; silently FAILED otherwise
            in_hold = commander.nav_state in ARDUCOPTER_USER_TAKEOFF_HOLDS
            if not (commander.armed and commander.landed and altitude > 0.0
                    and (commander.nav_state in ARDUCOPTER_GUIDED or in_hold)):
                return mavlink.MAV_RESULT_FAILED, None
            return self._mode_result(NavState.TAKEOFF, commander.takeoff(now_us, altitude, in_hold), target)
        return self._mode_result(NavState.TAKEOFF, commander.takeoff(now_us, altitude), target)

    def _land(self, p, frame, is_int, target, now_us):
        answer = self._mode_result(NavState.LAND, self._commander.land(now_us), target)
        return self._info_if_accepted(answer, "Landing at current position", target)

    def _rtl(self, p, frame, is_int, target, now_us):
        answer = self._mode_result(NavState.RTL, self._commander.rtl(now_us), target)
        return self._info_if_accepted(answer, "Returning to launch", target)

    def _mission_start(self, p, frame, is_int, target, now_us):
        first = int(p[0]) if math.isfinite(p[0]) and p[0] > 0 else None
        outcome = self._commander.mission_start(now_us, first)
        if self._profile.autopilot != PX4:
            return self._mode_result(NavState.MISSION, outcome, target)
        if outcome.reason == NO_MISSION:
            return mavlink.MAV_RESULT_DENIED, lambda: self._status_text(
                mavlink.MAV_SEVERITY_CRITICAL, "Mission start denied! No valid mission", target)
        if outcome.accepted and not self._commander.armed:  # PX4 arms for a mission start
            arming = self._arm(now_us)
            if not arming.accepted:  # the arming's reason, then the mode's refusal
                result, refusal = self._mode_result(NavState.MISSION, arming, target)
                return result, lambda: (self._status_text(mavlink.MAV_SEVERITY_CRITICAL, arming.reason, target),
                                        refusal())
        return self._mode_result(NavState.MISSION, outcome, target)

    def _reposition(self, p, frame, is_int, target, now_us):
        if is_int and frame not in GLOBAL_INT_FRAMES | RELATIVE_INT_FRAMES:
            return MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME, None
        flags = int(p[1]) if math.isfinite(p[1]) else 0
        commander = self._commander
        autopilot = self._profile.autopilot
        if autopilot == PX4 and flags != mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE:  # exactly that flag
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        if (autopilot == ARDUPILOT and not flags & mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
                and commander.nav_state not in ARDUCOPTER_GUIDED):
            return mavlink.MAV_RESULT_DENIED, None
        target_ned = self._positions.ned_of(p[4], p[5], p[6], is_int, frame)
        if target_ned is None:
            return mavlink.MAV_RESULT_DENIED, None
        was_holding = commander.nav_state is NavState.HOLD
        outcome = commander.reposition(now_us, target_ned, p[3])
        if autopilot == PX4 and outcome.accepted and commander.armed:
            # navigator: param1 > 0 is the speed there; without one, entering Hold resets the cruise
            if math.isfinite(p[0]) and p[0] > 0.0:
                commander.change_speed(now_us, p[0], mavlink.SPEED_TYPE_GROUNDSPEED)
            elif not was_holding:
                commander.change_speed(now_us, -2.0, mavlink.SPEED_TYPE_GROUNDSPEED)
        return self._mode_result(NavState.HOLD, outcome, target)

    def _orbit(self, p, frame, is_int, target, now_us):
        """PX4's DO_ORBIT (QGC's fly-view Orbit, COMMAND_INT in MAV_FRAME_GLOBAL): the mode change
        answers (ACCEPTED, or refused as any mode change); the circle's own refusal (radius out of
        range) comes as a STATUSTEXT after an ACCEPTED, as PX4's flight task says it. ArduCopter
        has no DO_ORBIT (its Circle mode is not built in)."""
        if self._profile.autopilot == ARDUPILOT:
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        if is_int and frame not in GLOBAL_INT_FRAMES | RELATIVE_INT_FRAMES:
            return MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME, None
        center = self._positions.ned_of(p[4], p[5], p[6], is_int, frame)
        if center is None:
            return mavlink.MAV_RESULT_DENIED, None
        outcome = self._commander.orbit(now_us, p[0], p[1], p[2], center)
        return self._mode_result(NavState.ORBIT, outcome, target)

    def _set_roi_location(self, p, frame, is_int, target, now_us):
        """DO_SET_ROI_LOCATION: the vehicle's nose on the point in its auto modes until cleared
        (slidequad_fc/modes/roi.py); a point without latitude and longitude is DENIED."""
        if is_int and frame not in GLOBAL_INT_FRAMES | RELATIVE_INT_FRAMES:
            return MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME, None
        roi = self._positions.ned_of(p[4], p[5], p[6], is_int, frame)
        if roi is None or math.isnan(roi[0]):
            return mavlink.MAV_RESULT_DENIED, None
        return self._result(self._commander.set_roi(now_us, roi), target)

    def _set_roi_none(self, p, frame, is_int, target, now_us):
        return self._result(self._commander.set_roi(now_us, None), target)

    def _change_speed(self, p, frame, is_int, target, now_us):
        commander = self._commander
        autopilot = self._profile.autopilot
        if autopilot == PX4:
            # navigator: a positive speed is the cruise (ground or air alike), anything else resets
            # it; always ACCEPTED
            speed = p[1] if math.isfinite(p[1]) and p[1] > 0.0 else -2.0
            commander.change_speed(now_us, speed, mavlink.SPEED_TYPE_GROUNDSPEED)
            return mavlink.MAV_RESULT_ACCEPTED, None
        if autopilot == ARDUPILOT:
            # ArduCopter: a positive speed, param1 3 descent, 2 climb, else horizontal; only the
            # modes with a speed of their own (GUIDED, AUTO) take it
            if not (math.isfinite(p[1]) and p[1] > 0.0) or commander.nav_state not in ARDUCOPTER_GUIDED | {
                    NavState.MISSION}:
                return mavlink.MAV_RESULT_FAILED, None
            kind = p[0] if math.isfinite(p[0]) else 0.0
            speed_type = (mavlink.SPEED_TYPE_DESCENT_SPEED if kind > 2.9 else mavlink.SPEED_TYPE_CLIMB_SPEED
                          if kind > 1.9 else mavlink.SPEED_TYPE_GROUNDSPEED)
            return self._result(commander.change_speed(now_us, p[1], speed_type), target, mavlink.MAV_RESULT_FAILED)
        speed_type = int(p[0]) if math.isfinite(p[0]) else mavlink.SPEED_TYPE_GROUNDSPEED
        return self._result(commander.change_speed(now_us, p[1], speed_type), target)

    def _set_mission_current(self, p, frame, is_int, target, now_us):
        if not math.isfinite(p[0]) or p[0] < 0:
            return mavlink.MAV_RESULT_DENIED, None
        ok = self._set_current_item(int(p[0]))
        if not ok:
            return mavlink.MAV_RESULT_FAILED, None
        outcome = self._commander.set_mission_current(now_us, int(p[0]), p[1] == 1.0)
        return self._result(outcome, target)

    def _set_home(self, p, frame, is_int, target, now_us):
        commander = self._commander
        if p[0] == 1.0:
            return self._result(commander.set_home(now_us), target)
        lat, lon = (p[4] / 1e7, p[5] / 1e7) if is_int else (p[4], p[5])
        if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(p[6])
                and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return mavlink.MAV_RESULT_DENIED, None
        return self._result(commander.set_home(now_us, GeodeticPoint(lat, lon, p[6])), target)

    def _failure_injection(self, p, frame, is_int, target, now_us):
        """PX4's MAV_CMD_INJECT_FAILURE: its link refuses it with DENIED while SYS_FAILURE_EN is 0,
        whatever it asks; then the simulated hardware answers ACCEPTED, or UNSUPPORTED for what it
        cannot fail that way (params rounded as PX4 rounds them). No STATUSTEXT: PX4 logs the
        injection on its console only. ArduPilot has no such command (its SITL fails through SIM_ parameters)."""
        if self._profile.autopilot == ARDUPILOT:
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        # rounded as PX4's (int)(p + 0.5f): towards zero after the half
        unit, failure, instance = (int(v + 0.5) if math.isfinite(v) else None for v in p[:3])
        outcome = self._inject_failure(FAILURE_UNITS.get(unit), FAILURE_TYPES.get(failure),
                                       -1 if instance is None else instance)
        return INJECTION_RESULTS[outcome], None

    def _set_actuator(self, p, frame, is_int, target, now_us):
        """PX4: param1-6 the values of actuators 1-6 (-1..1, NaN unchanged) of actuator set param7
        (rounded), for the outputs whose function is "Peripheral via Actuator Set n"; in COMMAND_INT
        actuators 5 and 6 are x and y in 1e-7 units, INT32_MAX unset, and the set index is z.
        Always ACCEPTED (PX4 hands it on; an index other than 0 changes nothing). ArduCopter: not a
        command it takes here."""
        if self._profile.autopilot != PX4:
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        values = list(p[:6])
        if is_int:
            values[4:6] = (math.nan if v == INT32_MAX else v / ACTUATOR_SET_INT_SCALE for v in p[4:6])
        index = int(p[6] + 0.5) if math.isfinite(p[6]) else 0
        self._set_actuators(tuple(values), index)
        return mavlink.MAV_RESULT_ACCEPTED, None

    _HANDLERS = {
        mavlink.MAV_CMD_REQUEST_MESSAGE: _request_message,
        mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _request_autopilot_capabilities,
        mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION: _request_protocol_version,
        mavlink.MAV_CMD_GET_HOME_POSITION: _get_home_position,
        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
        mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: _get_message_interval,
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
        mavlink.MAV_CMD_RUN_PREARM_CHECKS: _run_prearm_checks,
        mavlink.MAV_CMD_DO_SET_MODE: _do_set_mode,
        mavlink.MAV_CMD_DO_SET_STANDARD_MODE: _do_set_standard_mode,
        mavlink.MAV_CMD_NAV_TAKEOFF: _takeoff,
        mavlink.MAV_CMD_NAV_LAND: _land,
        mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: _rtl,
        mavlink.MAV_CMD_MISSION_START: _mission_start,
        mavlink.MAV_CMD_DO_REPOSITION: _reposition,
        mavlink.MAV_CMD_DO_CHANGE_SPEED: _change_speed,
        mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: _set_mission_current,
        mavlink.MAV_CMD_DO_SET_HOME: _set_home,
        mavlink.MAV_CMD_INJECT_FAILURE: _failure_injection,
        mavlink.MAV_CMD_DO_ORBIT: _orbit,
        mavlink.MAV_CMD_DO_SET_ROI_LOCATION: _set_roi_location,
        mavlink.MAV_CMD_DO_SET_ROI_NONE: _set_roi_none,
        mavlink.MAV_CMD_DO_SET_ACTUATOR: _set_actuator,
    }

    # ------------------------------------------------------------------ streams
    def _request_data_stream(self, msg, target) -> None:
        messages = DATA_STREAM_GROUPS.get(msg.req_stream_id)
        if messages is None:
            return
        streams = self._streams_for(target)
        for msg_id in messages:
            streams.set_rate_hz(msg_id, msg.req_message_rate if msg.start_stop else 0)


def _has_custom_flag(base_mode: float) -> bool:
    return math.isfinite(base_mode) and bool(int(base_mode) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
