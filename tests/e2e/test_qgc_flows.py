"""QGroundControl's fly-view actions, message for message (tests/e2e/qgc_sequences.py), against
`slidequad-sitl` in its own process, and the state the real autopilot ends in.

PX4 (the default profile) and ArduCopter (`--profile ardupilot`) each get one vehicle for the
whole module, brought back to the ground, disarmed, between tests (a vehicle that cannot be is
started again). What each action must end in is what PX4 / ArduCopter do (issue-10 research,
sections 1.4, 1.5, 2, 6), not what the emulator happened to do: modes as HEARTBEAT custom_mode,
armed, EXTENDED_SYS_STATE landed state, GLOBAL_POSITION_INT altitudes and positions, COMMAND_ACK
results, MISSION_ITEM_REACHED. Durations are the vehicle's (time_boot_ms), never the wall clock's;
the waits are bounded on the wall clock, as QGC's are.

The last test checks the driver itself against a silent fake autopilot: only QGC's four retried
commands go out again (confirmation counting up), the rest once, then NO_RESPONSE.

Tolerances: the figures measured over runs of this file, about doubled (the constants below say
which figure each comes from); every test prints what it measured (pytest -rP).
"""

from __future__ import annotations

import threading
import time

import pytest
from qgc_sequences import (ACK_TIMEOUT_S, ARDUCOPTER_MODES, LOCAL_REFUSAL, NAN, NO_RESPONSE, PX4_MODES,
                           ArduCopterFlyView, Px4FlyView, Qgc, QgcError, distance_m, mavlink, mission_item,
                           offset)  # first: it makes pymavlink speak MAVLink 2
from pymavlink import mavutil

from conftest import free_port
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
ON_GROUND, IN_AIR, LANDING = (mavlink.MAV_LANDED_STATE_ON_GROUND, mavlink.MAV_LANDED_STATE_IN_AIR,
                              mavlink.MAV_LANDED_STATE_LANDING)
# Twice the other e2e tests' speed-up, to keep ~40 flights within a minute of wall time per profile:
# QGC's timeouts stay wall-clock, and paced lockstep flies the same flights slower on a slower machine.
SPEEDUP = "8"
TAKEOFF_M = 2.5          # QGC's default takeoff slider
RTL_RETURN_ALT_M = 5.0   # set at boot (default 10 m): the return climbs, in less flying time
COM_DISARM_LAND_S = 2.0  # PX4's defaults, which the vehicle boots with
COM_DISARM_PRFLT_S = 10.0
HB_PERIOD_S = 1.0        # HEARTBEAT is 1 Hz of vehicle time: a disarm is seen up to this late
ACCEPTANCE_M = 0.5       # the plans' acceptance radius (PX4's NAV_ACC_RAD default)
FLIGHT_S = 90.0          # wall-clock bound of one flight phase (a loaded machine runs the vehicle slower)

# Tolerances: the largest figure measured (printed by each test, pytest -rP; four runs of the file at
# 4x and 8x, 2026-12-17, a shared 2-core machine), about doubled
HOVER_ALT_TOL_M = 0.1    # altitude held after a takeoff or an altitude change, about the target (0.05)
HOLD_DRIFT_M = 0.25      # horizontal wander while holding, once stopped (0.15)
ARRIVAL_TOL_M = 0.3      # horizontal distance from a go-to target once stopped (0.22)
TOUCHDOWN_TOL_M = 0.3    # horizontal distance of a landing from where it was meant to be (0.17)
SPEED_TOL_M_S = 0.1      # cruise ground speed about the speed set, mid-leg (0.06)
RETURN_ALT_TOL_M = 0.2   # the return's highest point about RTL_RETURN_ALT (0.05)
BRAKING_SLACK_M = 0.5    # a stop's overshoot beyond its braking distance at half the deceleration
POSITION_PERIOD_S = 0.2  # GLOBAL_POSITION_INT at 5 Hz of vehicle time (PX4's GCS link rate)
FAR_M = 40.0             # go-to targets and waypoints this far are never reached before the test's command
MPC_ACC_HOR_M_S2 = 3.0   # PX4's default horizontal acceleration (the vehicle's too)
BRAKE_DECEL_M_S2 = 7.5   # ArduCopter BRAKE's stopping deceleration


# ----------------------------------------------------------------------------------- the shared vehicles
class SharedVehicle:
    """One emulator and its QGC, for a module's tests of one profile; `ready()` hands it over on the
    ground, disarmed (started again if it cannot be brought back)."""

    def __init__(self, start, profile: str, plugin: type[Qgc]):
        self._start, self._profile, self._plugin = start, profile, plugin
        self.process = None
        self.qgc: Qgc | None = None

    def boot(self) -> None:
        if self.qgc is not None:
            self.qgc.close()
            self.process.stop()
        port = free_port()
        self.process = self._start(["--speedup", SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}",
                                    "--profile", self._profile, "--no-log",
                                    "--param", f"RTL_RETURN_ALT={RTL_RETURN_ALT_M:g}"])
        self.qgc = self._plugin(f"udpout:127.0.0.1:{port}")
        qgc = self.qgc
        qgc.wait(lambda: qgc.home_amsl_m is not None and qgc.position is not None and _prearm_ok(qgc), 120.0,
                 "home, position and pre-arm checks after boot")

    def ready(self) -> Qgc:
        if self.qgc is None:
            self.boot()
        try:
            self._back_on_the_ground()
        except QgcError:
            self.boot()
        return self.qgc

    def _back_on_the_ground(self) -> None:
        qgc = self.qgc
        qgc.fresh("HEARTBEAT", "EXTENDED_SYS_STATE")
        if qgc.armed:
            if not (qgc.landed_state == ON_GROUND and qgc.disarm() == ACCEPTED):
                land = PX4_MODES["Land"] if isinstance(qgc, Px4FlyView) else ARDUCOPTER_MODES["Land"]
                qgc.set_flight_mode_and_validate(land)
            qgc.wait(lambda: not qgc.armed, FLIGHT_S, "disarmed, to reset the vehicle")
        if isinstance(qgc, Px4FlyView) and not qgc.set_flight_mode_and_validate(PX4_MODES["Hold"]):
            raise QgcError("Hold not shown on the ground")
        qgc.wait(lambda: _prearm_ok(qgc), 30.0, "pre-arm checks")

    def output(self) -> str:
        return self.process.output[-3000:] if self.process else ""


def _prearm_ok(qgc: Qgc) -> bool:
    status = qgc.latest.get("SYS_STATUS")
    return status is not None and bool(status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK)


@pytest.fixture(scope="module")
def px4_vehicle(module_sitl_process):
    vehicle = SharedVehicle(module_sitl_process, "px4", Px4FlyView)
    yield vehicle
    if vehicle.qgc is not None:
        vehicle.qgc.close()


@pytest.fixture(scope="module")
def copter_vehicle(module_sitl_process):
    vehicle = SharedVehicle(module_sitl_process, "ardupilot", ArduCopterFlyView)
    yield vehicle
    if vehicle.qgc is not None:
        vehicle.qgc.close()


@pytest.fixture
def px4(px4_vehicle) -> Px4FlyView:
    """QGC on the PX4 vehicle, landed and disarmed in Hold."""
    return px4_vehicle.ready()


@pytest.fixture
def copter(copter_vehicle) -> ArduCopterFlyView:
    """QGC on the ArduCopter vehicle, landed and disarmed."""
    return copter_vehicle.ready()


# ----------------------------------------------------------------------------------- helpers
def where(qgc: Qgc) -> tuple[float, float]:
    return qgc.position.lat_deg, qgc.position.lon_deg


def home(qgc: Qgc) -> tuple[float, float]:
    return qgc.home_lat_lon


def values(changes) -> list[int]:
    return [change.value for change in changes]


def settle(qgc: Qgc, what: str, speed_m_s: float = 0.15, for_s: float = 1.0) -> None:
    """Until the vehicle has stayed stopped (ground speed and climb rate below `speed_m_s`) for `for_s`
    of its time: a hard stop may overshoot and come back, passing through zero on the way."""
    def stopped():
        recent = [s for s in qgc.record.samples if s.sim_s >= qgc.sim_s - for_s]
        return (len(recent) >= 3 and recent[-1].sim_s - recent[0].sim_s >= 0.8 * for_s
                and all(s.ground_speed_m_s < speed_m_s and abs(s.climb_m_s) < speed_m_s for s in recent))
    qgc.wait(stopped, FLIGHT_S, what)


def hover_samples(qgc: Qgc, wall_s: float = 1.0):
    """The positions of `wall_s` of holding."""
    mark = qgc.mark()
    qgc.pump(wall_s)
    return qgc.since(mark, "samples")


def max_drift_m(samples, point: tuple[float, float]) -> float:
    return max(distance_m((s.lat_deg, s.lon_deg), point) for s in samples)


def closest_m(samples, point: tuple[float, float]) -> float:
    return min(distance_m((s.lat_deg, s.lon_deg), point) for s in samples)


def px4_airborne(px4: Px4FlyView) -> None:
    """QGC's Takeoff to TAKEOFF_M, until it holds there."""
    assert px4.takeoff(TAKEOFF_M) == (ACCEPTED, ACCEPTED), px4.describe()
    px4.wait(lambda: px4.custom_mode == PX4_MODES["Hold"] and px4.landed_state == IN_AIR, FLIGHT_S,
             "Hold, in the air, after the takeoff")
    settle(px4, "hovering after the takeoff")


def copter_airborne(copter: ArduCopterFlyView) -> None:
    """QGC's Takeoff (Guided, arm, NAV_TAKEOFF) to TAKEOFF_M above home, until it hovers there."""
    assert copter.takeoff(TAKEOFF_M) == ACCEPTED, copter.describe()
    copter.wait(lambda: abs(copter.position.relative_m - TAKEOFF_M) < HOVER_ALT_TOL_M and copter.landed_state == IN_AIR,
                FLIGHT_S, f"at {TAKEOFF_M} m above home")
    settle(copter, "hovering after the takeoff")


def wait_landed_disarmed(qgc: Qgc, what: str) -> None:
    qgc.wait(lambda: not qgc.armed and qgc.landed_state == ON_GROUND, FLIGHT_S, what)


def reached_speed(qgc: Qgc, speed_m_s: float, what: str) -> None:
    qgc.wait(lambda: qgc.position.ground_speed_m_s > speed_m_s, FLIGHT_S, what)


def braking_bound_m(speed_m_s: float, deceleration_m_s2: float) -> float:
    """The longest stop allowed from `speed_m_s` (the last position before the command was answered):
    at half the deceleration, plus the way flown until the next position, plus BRAKING_SLACK_M."""
    return speed_m_s ** 2 / deceleration_m_s2 + speed_m_s * POSITION_PERIOD_S + BRAKING_SLACK_M


def sample_at(qgc: Qgc, sim_s: float):
    """The last position at or before the vehicle's time `sim_s`."""
    return [s for s in qgc.record.samples if s.sim_s <= sim_s][-1]


def answered_s(qgc: Qgc, command: int) -> float:
    """The vehicle's time of the last COMMAND_ACK for `command`."""
    return [ack for ack in qgc.record.acks if ack.command == command][-1].sim_s


def figures(**measured: float) -> None:
    """Print what a test measured (pytest -rP shows it): the tolerances come from these."""
    print(" ".join(f"{name}={value:.3f}" for name, value in measured.items()))


# ----------------------------------------------------------------------------------- PX4
def test_px4_takeoff_left_disarmed_does_nothing_and_an_unflown_arm_disarms_itself(px4):
    # GIVEN the vehicle on the ground, disarmed
    start = px4.position
    # WHEN only the first half of QGC's takeoff happens (the NAV_TAKEOFF; its ARM never sent)
    result = px4.command(mavlink.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, start.amsl_m + TAKEOFF_M)
    # THEN PX4 accepts it and shows Takeoff, but nothing moves: disarmed, on the ground
    assert result == ACCEPTED, px4.describe()
    px4.wait(lambda: px4.custom_mode == PX4_MODES["Takeoff"], 5.0, "Takeoff shown")
    mark = px4.mark()
    px4.pump(2.0)
    assert not px4.armed and px4.landed_state == ON_GROUND, px4.describe()
    assert values(px4.since(mark, "armed")) == [], px4.describe()
    assert all(abs(s.amsl_m - start.amsl_m) < 0.1 for s in px4.since(mark, "samples")), px4.describe()
    # WHEN switched to Hold, armed from the Arm slider (COMPONENT_ARM_DISARM 1), and never flown
    assert px4.set_flight_mode_and_validate(PX4_MODES["Hold"]), px4.describe()
    arm = px4.send_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert px4.result_of(arm) == ACCEPTED, px4.describe()
    armed_s = arm.answered_sim_s
    mark = px4.mark()
    px4.wait(lambda: px4.armed, 5.0, "armed shown")
    px4.wait(lambda: not px4.armed, FLIGHT_S, "disarmed by itself")
    # THEN it disarms itself COM_DISARM_PRFLT after arming, having stayed on the ground
    disarmed_s = px4.record.armed[-1].sim_s
    figures(arm_to_disarm_s=disarmed_s - armed_s)
    assert COM_DISARM_PRFLT_S - 0.5 <= disarmed_s - armed_s <= COM_DISARM_PRFLT_S + HB_PERIOD_S + 0.5, \
        (armed_s, disarmed_s)
    assert set(values(px4.since(mark, "landed"))) <= {ON_GROUND}, px4.describe()
    assert max(s.relative_m for s in px4.since(mark, "samples")) < 0.2


def test_px4_takeoff_climbs_to_the_amsl_altitude_sent_and_holds(px4):
    # GIVEN the vehicle on the ground, disarmed
    start, mark = px4.position, px4.mark()
    # WHEN QGC takes off: NAV_TAKEOFF to current AMSL + 2.5 m while disarmed, then ARM on its ACCEPTED
    assert px4.takeoff(TAKEOFF_M) == (ACCEPTED, ACCEPTED), px4.describe()
    px4.wait(lambda: px4.custom_mode == PX4_MODES["Hold"] and px4.landed_state == IN_AIR, FLIGHT_S,
             "Hold, in the air, after the takeoff")
    settle(px4, "hovering after the takeoff")
    hover = hover_samples(px4)
    # THEN it went Takeoff -> Hold (AUTO.TAKEOFF -> AUTO.LOITER), armed, and hovers at that altitude
    modes = values(px4.since(mark, "modes"))
    assert modes[-2:] == [PX4_MODES["Takeoff"], PX4_MODES["Hold"]], [hex(m) for m in modes]
    assert px4.armed
    assert IN_AIR in values(px4.since(mark, "landed"))
    target_amsl_m = start.amsl_m + TAKEOFF_M
    altitude_error_m = max(abs(s.amsl_m - target_amsl_m) for s in hover)
    drift_m = max_drift_m(hover, (start.lat_deg, start.lon_deg))
    figures(altitude_error_m=altitude_error_m, drift_m=drift_m)
    assert altitude_error_m < HOVER_ALT_TOL_M, (target_amsl_m, [round(s.amsl_m, 2) for s in hover])
    # straight up, where it stood
    assert drift_m < HOLD_DRIFT_M


def test_px4_land_descends_where_it_is_and_disarms_after_com_disarm_land(px4):
    # GIVEN the vehicle hovering after QGC's takeoff
    px4_airborne(px4)
    over = where(px4)
    mark = px4.mark()
    # WHEN QGC's Land: SET_MODE Land, validated by the HEARTBEAT
    assert px4.land(), px4.describe()
    wait_landed_disarmed(px4, "landed and disarmed")
    # THEN it descended (LANDING), touched down below where it was, and disarmed COM_DISARM_LAND later
    landed = px4.since(mark, "landed")
    assert values(landed)[-2:] == [LANDING, ON_GROUND], values(landed)
    touchdown_s = landed[-1].sim_s
    disarmed_s = px4.record.armed[-1].sim_s
    figures(touchdown_to_disarm_s=disarmed_s - touchdown_s, touchdown_offset_m=distance_m(where(px4), over))
    assert COM_DISARM_LAND_S - 1.0 <= disarmed_s - touchdown_s <= COM_DISARM_LAND_S + HB_PERIOD_S + 0.5, \
        (touchdown_s, disarmed_s)
    assert distance_m(where(px4), over) < TOUCHDOWN_TOL_M
    assert px4.position.relative_m < 0.2


def test_px4_return_climbs_flies_home_and_lands(px4):
    # GIVEN the vehicle hovering 6 m from home after a takeoff and a go-to
    px4_airborne(px4)
    assert px4.go_to_location(*offset(*home(px4), 4.0, 4.5)) == ACCEPTED, px4.describe()
    px4.wait(lambda: distance_m(where(px4), home(px4)) > 5.5, FLIGHT_S, "away from home")
    settle(px4, "at the go-to point")
    mark = px4.mark()
    # WHEN QGC's RTL: SET_MODE Return
    assert px4.rtl(), px4.describe()
    wait_landed_disarmed(px4, "home, landed and disarmed")
    # THEN it climbed to RTL_RETURN_ALT, came home and landed there
    flown = px4.since(mark, "samples")
    figures(peak_relative_m=max(s.relative_m for s in flown), home_offset_m=distance_m(where(px4), home(px4)))
    assert abs(max(s.relative_m for s in flown) - RTL_RETURN_ALT_M) < RETURN_ALT_TOL_M, \
        max(s.relative_m for s in flown)
    assert PX4_MODES["Return"] in values(px4.since(mark, "modes"))
    assert distance_m(where(px4), home(px4)) < TOUCHDOWN_TOL_M
    assert values(px4.since(mark, "landed"))[-1] == ON_GROUND


def test_px4_hold_stops_a_go_to_short_of_its_target(px4):
    # GIVEN the vehicle cruising towards a go-to point far north
    px4_airborne(px4)
    target = offset(*where(px4), FAR_M, 0.0)
    assert px4.go_to_location(*target) == ACCEPTED, px4.describe()
    reached_speed(px4, 3.0, "cruising to the go-to point")
    # WHEN QGC's Hold: DO_REPOSITION -1, 1, 0, NaN x4
    assert px4.hold() == ACCEPTED, px4.describe()
    at_hold = sample_at(px4, answered_s(px4, mavlink.MAV_CMD_DO_REPOSITION))
    settle(px4, "stopped after Hold")
    hold = hover_samples(px4)
    # THEN it braked to a stop on the way, within the braking distance of its speed then, and holds there in Hold
    assert px4.custom_mode == PX4_MODES["Hold"]
    stop = where(px4)
    braking_m = distance_m(stop, (at_hold.lat_deg, at_hold.lon_deg))
    figures(speed_at_hold_m_s=at_hold.ground_speed_m_s, braking_m=braking_m,
            short_of_target_m=distance_m(stop, target), drift_m=max_drift_m(hold, stop))
    assert distance_m(stop, target) > 5.0, distance_m(stop, target)
    assert braking_m < braking_bound_m(at_hold.ground_speed_m_s, MPC_ACC_HOR_M_S2), braking_m
    assert max_drift_m(hold, stop) < HOLD_DRIFT_M


def test_px4_pause_stops_then_changes_altitude(px4):
    # GIVEN the vehicle cruising towards a go-to point far north
    px4_airborne(px4)
    target = offset(*where(px4), FAR_M, 0.0)
    assert px4.go_to_location(*target) == ACCEPTED, px4.describe()
    reached_speed(px4, 3.0, "cruising to the go-to point")
    relative_before_m = px4.position.relative_m
    # WHEN the fly view's Pause with the altitude slider at +1 m: the all-NaN DO_REPOSITION, then on
    # its ACCEPTED a second one with only param7 = home AMSL + current relative + 1 m
    assert px4.pause(1.0) == (ACCEPTED, ACCEPTED), px4.describe()
    px4.wait(lambda: abs(px4.position.relative_m - (relative_before_m + 1.0)) < HOVER_ALT_TOL_M, FLIGHT_S,
             "1 m higher")
    settle(px4, "stopped after Pause")
    hold = hover_samples(px4)
    # THEN it stopped short of the target, 1 m higher, and holds there
    stop = where(px4)
    figures(short_of_target_m=distance_m(stop, target), drift_m=max_drift_m(hold, stop),
            altitude_error_m=max(abs(s.relative_m - (relative_before_m + 1.0)) for s in hold))
    assert distance_m(stop, target) > 5.0
    assert all(abs(s.relative_m - (relative_before_m + 1.0)) < HOVER_ALT_TOL_M for s in hold), \
        (relative_before_m, [round(s.relative_m, 2) for s in hold])
    assert max_drift_m(hold, stop) < HOLD_DRIFT_M
    assert px4.custom_mode == PX4_MODES["Hold"]


def test_px4_go_to_location_flies_there_at_the_same_altitude(px4):
    # GIVEN the vehicle hovering after a takeoff
    px4_airborne(px4)
    amsl_m = px4.amsl_m()
    target = offset(*where(px4), 4.0, -3.0)
    # WHEN QGC's Go to location: COMMAND_INT DO_REPOSITION, MAV_FRAME_GLOBAL, x/y degE7, z = current AMSL
    assert px4.go_to_location(*target) == ACCEPTED, px4.describe()
    px4.wait(lambda: distance_m(where(px4), target) < 1.0, FLIGHT_S, "near the go-to point")
    settle(px4, "stopped at the go-to point")
    there = hover_samples(px4)
    # THEN it holds on the point, at the altitude it had, in Hold
    figures(arrival_m=max_drift_m(there, target), altitude_error_m=max(abs(s.amsl_m - amsl_m) for s in there))
    assert max_drift_m(there, target) < ARRIVAL_TOL_M, max_drift_m(there, target)
    assert all(abs(s.amsl_m - amsl_m) < HOVER_ALT_TOL_M for s in there)
    assert px4.custom_mode == PX4_MODES["Hold"]


def test_px4_change_altitude_climbs_in_place(px4):
    # GIVEN the vehicle hovering after a takeoff
    px4_airborne(px4)
    over, relative_m = where(px4), px4.position.relative_m
    # WHEN QGC's Change altitude by +1.5 m: DO_REPOSITION with only param7 = home + relative + 1.5 (AMSL)
    assert px4.change_altitude(1.5) == ACCEPTED, px4.describe()
    px4.wait(lambda: abs(px4.position.relative_m - (relative_m + 1.5)) < HOVER_ALT_TOL_M, FLIGHT_S,
             "at the new altitude")
    settle(px4, "holding the new altitude")
    hold = hover_samples(px4)
    # THEN it holds 1.5 m higher, over the same point, in Hold
    figures(altitude_error_m=max(abs(s.relative_m - (relative_m + 1.5)) for s in hold),
            drift_m=max_drift_m(hold, over))
    assert all(abs(s.relative_m - (relative_m + 1.5)) < HOVER_ALT_TOL_M for s in hold)
    assert max_drift_m(hold, over) < HOLD_DRIFT_M
    assert px4.custom_mode == PX4_MODES["Hold"]


def px4_plan(qgc: Qgc, legs_neu_m) -> tuple[list, list[tuple[float, float]]]:
    """QGC's plan: a takeoff to TAKEOFF_M, waypoints (north, east, up) from home, a landing at the
    last one. PX4 gets it without QGC's home item 0. Returns the items and the waypoints' positions."""
    lat, lon = home(qgc)
    points = [offset(lat, lon, north, east) for north, east, _ in legs_neu_m]
    items = [mission_item(mavlink.MAV_CMD_NAV_TAKEOFF, lat, lon, TAKEOFF_M)]
    items += [mission_item(mavlink.MAV_CMD_NAV_WAYPOINT, *point, up, (0.0, ACCEPTANCE_M, 0.0, NAN))
              for point, (_, _, up) in zip(points, legs_neu_m)]
    items.append(mission_item(mavlink.MAV_CMD_NAV_LAND, *points[-1], 0.0))
    return items, points


def test_px4_mission_start_flies_the_plan_and_reports_each_item(px4):
    # GIVEN a plan uploaded with the mission protocol
    items, points = px4_plan(px4, [(5.0, 0.0, TAKEOFF_M), (5.0, 5.0, 3.5)])
    assert px4.upload_mission(items) == mavlink.MAV_MISSION_ACCEPTED
    mark = px4.mark()
    # WHEN QGC's Start mission: SET_MODE Mission (validated), then ARM (validated); no MISSION_START
    assert px4.start_mission() == (True, True), px4.describe()
    wait_landed_disarmed(px4, "the mission flown, landed and disarmed")
    # THEN every item was reached in order, through the waypoints, landing at the last one
    assert values(px4.since(mark, "reached")) == list(range(len(items))), px4.since(mark, "reached")
    flown = px4.since(mark, "samples")
    figures(**{f"closest_{i}_m": closest_m(flown, point) for i, point in enumerate(points)},
            touchdown_offset_m=distance_m(where(px4), points[-1]))
    assert all(closest_m(flown, point) < ACCEPTANCE_M for point in points)
    assert distance_m(where(px4), points[-1]) < TOUCHDOWN_TOL_M
    assert PX4_MODES["Mission"] in values(px4.since(mark, "modes"))


def test_px4_set_waypoint_jumps_the_mission_ahead(px4):
    # GIVEN a mission flying to its first waypoint
    items, points = px4_plan(px4, [(FAR_M, 0.0, TAKEOFF_M), (FAR_M, 8.0, TAKEOFF_M), (0.0, 8.0, TAKEOFF_M)])
    assert px4.upload_mission(items) == mavlink.MAV_MISSION_ACCEPTED
    mark = px4.mark()
    assert px4.start_mission() == (True, True), px4.describe()
    px4.wait(lambda: px4.mission_current == 1 and px4.position.ground_speed_m_s > 1.0, FLIGHT_S,
             "flying to the first waypoint")
    # WHEN QGC's "set waypoint" on its plan item 4 (the third waypoint): DO_SET_MISSION_CURRENT 3
    assert px4.set_current_mission_item(4) == ACCEPTED, px4.describe()
    px4.wait(lambda: px4.mission_current == 3, 10.0, "MISSION_CURRENT 3")
    wait_landed_disarmed(px4, "the rest of the mission flown, landed and disarmed")
    # THEN it flew straight there, skipping the others, and finished the plan from there
    assert values(px4.since(mark, "reached")) == [0, 3, 4], px4.since(mark, "reached")
    flown = px4.since(mark, "samples")
    figures(skipped_closest_m=closest_m(flown, points[1]), target_closest_m=closest_m(flown, points[2]),
            touchdown_offset_m=distance_m(where(px4), points[2]))
    assert closest_m(flown, points[1]) > 8.0
    assert closest_m(flown, points[2]) < ACCEPTANCE_M
    assert distance_m(where(px4), points[2]) < TOUCHDOWN_TOL_M


def test_px4_pause_mid_mission_then_continue_resumes_the_item(px4):
    # GIVEN a mission cruising to its waypoint 20 m north
    items, points = px4_plan(px4, [(20.0, 0.0, TAKEOFF_M)])
    assert px4.upload_mission(items) == mavlink.MAV_MISSION_ACCEPTED
    mark = px4.mark()
    assert px4.start_mission() == (True, True), px4.describe()
    px4.wait(lambda: px4.mission_current == 1 and px4.position.ground_speed_m_s > 3.0, FLIGHT_S,
             "cruising to the waypoint")
    # WHEN paused (the fly view's Pause, altitude unchanged) ...
    assert px4.pause(0.0) == (ACCEPTED, ACCEPTED), px4.describe()
    settle(px4, "stopped by the pause")
    hold = hover_samples(px4)
    # THEN it holds short of the waypoint in Hold, the mission still on that item
    figures(short_of_waypoint_m=distance_m(where(px4), points[0]), drift_m=max_drift_m(hold, where(px4)))
    assert px4.custom_mode == PX4_MODES["Hold"]
    assert distance_m(where(px4), points[0]) > 2.0
    assert max_drift_m(hold, where(px4)) < HOLD_DRIFT_M
    assert px4.mission_current == 1
    # WHEN QGC's Continue mission: SET_MODE Mission (already armed: no ARM)
    assert px4.start_mission() == (True, True), px4.describe()
    wait_landed_disarmed(px4, "the mission resumed, landed and disarmed")
    # THEN it went on to the waypoint and landed there
    assert values(px4.since(mark, "reached")) == [0, 1, 2], px4.since(mark, "reached")
    assert distance_m(where(px4), points[0]) < TOUCHDOWN_TOL_M


def _leg_speeds(samples, start: tuple[float, float], end: tuple[float, float]) -> list[float]:
    """Ground speeds in the middle fifth of the leg start -> end (after accelerating, before braking)."""
    length = distance_m(start, end)
    return [s.ground_speed_m_s for s in samples
            if 0.4 * length <= distance_m(start, (s.lat_deg, s.lon_deg)) <= 0.6 * length
            and distance_m(end, (s.lat_deg, s.lon_deg)) <= 0.6 * length]


def test_px4_change_speed_during_a_mission_sets_the_ground_speed(px4):
    # GIVEN a mission out 20 m north and back, cruising out at the default speed (MPC_XY_CRUISE, 5 m/s)
    items, points = px4_plan(px4, [(20.0, 0.0, TAKEOFF_M), (0.0, 0.0, TAKEOFF_M)])
    assert px4.upload_mission(items) == mavlink.MAV_MISSION_ACCEPTED
    mark = px4.mark()
    assert px4.start_mission() == (True, True), px4.describe()
    reached_speed(px4, 4.0, "cruising out")
    out = px4.since(mark, "samples")
    # WHEN QGC's Change speed to 2 m/s on the way out: DO_CHANGE_SPEED 1 (ground), 2, -1, 0
    assert px4.change_speed(2.0) == ACCEPTED, px4.describe()
    px4.wait(lambda: 1 in values(px4.since(mark, "reached")), FLIGHT_S, "the far waypoint reached")
    back_mark = px4.mark()
    wait_landed_disarmed(px4, "the mission flown, landed and disarmed")
    back = px4.since(back_mark, "samples")
    # THEN it flew back, mid-leg, at 2 m/s
    homeward = _leg_speeds(back, points[0], points[1])
    figures(outward_max_m_s=max(s.ground_speed_m_s for s in out), homeward_min_m_s=min(homeward, default=NAN),
            homeward_max_m_s=max(homeward, default=NAN))
    assert homeward and all(abs(v - 2.0) < SPEED_TOL_M_S for v in homeward), homeward


# ----------------------------------------------------------------------------------- ArduCopter
def test_ardupilot_takeoff_while_disarmed_fails(copter):
    # GIVEN the copter on the ground, disarmed, in Guided
    assert copter.set_mode("Guided"), copter.describe()
    start = copter.position
    # WHEN a NAV_TAKEOFF arrives before arming (QGC never sends it so; ArduCopter refuses it)
    result = copter.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, TAKEOFF_M)
    copter.pump(1.0)
    # THEN FAILED (do_user_takeoff: disarmed), and it stays on the ground, disarmed
    assert result == mavlink.MAV_RESULT_FAILED, copter.describe()
    assert not copter.armed and copter.landed_state == ON_GROUND
    assert abs(copter.position.amsl_m - start.amsl_m) < 0.1


def test_ardupilot_guided_takeoff_climbs_to_the_relative_altitude(copter):
    # GIVEN the copter on the ground, disarmed
    start, mark = copter.position, copter.mark()
    # WHEN QGC's Takeoff: DO_SET_MODE 1, 4 (Guided), ARM, NAV_TAKEOFF p7 = 2.5 m above home
    assert copter.takeoff(TAKEOFF_M) == ACCEPTED, copter.describe()
    copter.wait(lambda: abs(copter.position.relative_m - TAKEOFF_M) < HOVER_ALT_TOL_M, FLIGHT_S, "at 2.5 m")
    settle(copter, "hovering")
    hover = hover_samples(copter)
    # THEN it hovers there in Guided, over where it stood
    figures(altitude_error_m=max(abs(s.relative_m - TAKEOFF_M) for s in hover),
            drift_m=max_drift_m(hover, (start.lat_deg, start.lon_deg)))
    assert copter.custom_mode == ARDUCOPTER_MODES["Guided"] and copter.armed
    assert all(abs(s.relative_m - TAKEOFF_M) < HOVER_ALT_TOL_M for s in hover)
    assert max_drift_m(hover, (start.lat_deg, start.lon_deg)) < HOLD_DRIFT_M
    assert IN_AIR in values(copter.since(mark, "landed"))


def test_ardupilot_land_lands_where_it_is_and_disarms(copter):
    copter_airborne(copter)
    over, mark = where(copter), copter.mark()
    # WHEN QGC's Land: DO_SET_MODE 1, 9
    assert copter.set_mode("Land"), copter.describe()
    wait_landed_disarmed(copter, "landed and disarmed")
    # THEN it came straight down and disarmed
    figures(touchdown_offset_m=distance_m(where(copter), over))
    assert distance_m(where(copter), over) < TOUCHDOWN_TOL_M
    assert values(copter.since(mark, "landed"))[-1] == ON_GROUND


def test_ardupilot_rtl_returns_home_and_lands(copter):
    copter_airborne(copter)
    assert copter.go_to_location(*offset(*home(copter), 4.0, 4.5)) == ACCEPTED, copter.describe()
    copter.wait(lambda: distance_m(where(copter), home(copter)) > 5.5, FLIGHT_S, "away from home")
    settle(copter, "at the go-to point")
    mark = copter.mark()
    # WHEN QGC's RTL: DO_SET_MODE 1, 6
    assert copter.set_mode("RTL"), copter.describe()
    wait_landed_disarmed(copter, "home, landed and disarmed")
    # THEN it climbed to the return altitude, came home, landed and disarmed
    flown = copter.since(mark, "samples")
    figures(peak_relative_m=max(s.relative_m for s in flown), home_offset_m=distance_m(where(copter), home(copter)))
    assert abs(max(s.relative_m for s in flown) - RTL_RETURN_ALT_M) < RETURN_ALT_TOL_M
    assert distance_m(where(copter), home(copter)) < TOUCHDOWN_TOL_M


def test_ardupilot_loiter_holds_position_and_altitude(copter):
    copter_airborne(copter)
    over = where(copter)
    # WHEN QGC's Loiter (its take-control mode): DO_SET_MODE 1, 5
    assert copter.set_mode("Loiter"), copter.describe()
    hold = hover_samples(copter, 2.0)
    # THEN it holds where it was, at its altitude, in Loiter
    figures(drift_m=max_drift_m(hold, over), altitude_error_m=max(abs(s.relative_m - TAKEOFF_M) for s in hold))
    assert copter.custom_mode == ARDUCOPTER_MODES["Loiter"]
    assert max_drift_m(hold, over) < HOLD_DRIFT_M
    assert all(abs(s.relative_m - TAKEOFF_M) < HOVER_ALT_TOL_M for s in hold)


def test_ardupilot_brake_stops_a_go_to(copter):
    copter_airborne(copter)
    target = offset(*where(copter), FAR_M, 0.0)
    assert copter.go_to_location(*target) == ACCEPTED, copter.describe()
    reached_speed(copter, 3.0, "cruising to the go-to point")
    # WHEN QGC's Pause on ArduCopter: DO_SET_MODE 1, 17 (Brake)
    assert copter.set_mode("Brake"), copter.describe()
    at_brake = sample_at(copter, answered_s(copter, mavlink.MAV_CMD_DO_SET_MODE))
    settle(copter, "stopped by Brake")
    hold = hover_samples(copter)
    # THEN it stopped short of the target, within the braking distance of its speed then, and holds, in Brake
    assert copter.custom_mode == ARDUCOPTER_MODES["Brake"]
    braking_m = distance_m(where(copter), (at_brake.lat_deg, at_brake.lon_deg))
    figures(speed_at_brake_m_s=at_brake.ground_speed_m_s, braking_m=braking_m,
            short_of_target_m=distance_m(where(copter), target), drift_m=max_drift_m(hold, where(copter)))
    assert distance_m(where(copter), target) > 5.0
    assert braking_m < braking_bound_m(at_brake.ground_speed_m_s, BRAKE_DECEL_M_S2), braking_m
    assert max_drift_m(hold, where(copter)) < HOLD_DRIFT_M


def test_ardupilot_auto_mission_from_the_ground(copter):
    # GIVEN QGC's plan for ArduPilot: its home as item 0, a takeoff, two waypoints, a landing
    lat, lon = home(copter)
    points = [offset(lat, lon, 5.0, 0.0), offset(lat, lon, 5.0, 5.0)]
    items = [copter.home_item(), mission_item(mavlink.MAV_CMD_NAV_TAKEOFF, lat, lon, TAKEOFF_M, (0.0,) * 4),
             mission_item(mavlink.MAV_CMD_NAV_WAYPOINT, *points[0], TAKEOFF_M, (0.0, ACCEPTANCE_M, 0.0, 0.0)),
             mission_item(mavlink.MAV_CMD_NAV_WAYPOINT, *points[1], 3.5, (0.0, ACCEPTANCE_M, 0.0, 0.0)),
             mission_item(mavlink.MAV_CMD_NAV_LAND, *points[1], 0.0, (0.0,) * 4)]
    assert copter.upload_mission(items) == mavlink.MAV_MISSION_ACCEPTED
    mark = copter.mark()
    # WHEN QGC's Start mission on a disarmed copter: Guided, ARM, MISSION_START
    assert copter.start_mission() == ACCEPTED, copter.describe()
    copter.wait(lambda: copter.custom_mode == ARDUCOPTER_MODES["Auto"], 10.0, "Auto")
    wait_landed_disarmed(copter, "the mission flown, landed and disarmed")
    # THEN each item after home was reached in order (ArduPilot's numbering), landing at the last point
    assert values(copter.since(mark, "reached")) == [1, 2, 3, 4], copter.since(mark, "reached")
    flown = copter.since(mark, "samples")
    figures(**{f"closest_{i}_m": closest_m(flown, point) for i, point in enumerate(points)},
            touchdown_offset_m=distance_m(where(copter), points[1]))
    assert all(closest_m(flown, point) < ACCEPTANCE_M for point in points)
    assert distance_m(where(copter), points[1]) < TOUCHDOWN_TOL_M



# ----------------------------------------------------------------------------------- the driver itself
class SilentAutopilot:
    """A PX4 heartbeat on a loopback port that drops the first REQUEST_MESSAGE and never answers an
    ARM, noting every COMMAND_LONG as (command, confirmation): what QGC's queue does with silence."""

    def __init__(self, port: int):
        self.link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1)
        self.commands: list[tuple[int, int]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_beat_s = 0.0
        while not self._stop.is_set():
            if time.monotonic() >= next_beat_s:  # reaches QGC once its first heartbeat gave the address
                self.link.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                             mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MODES["Hold"],
                                             mavlink.MAV_STATE_STANDBY)
                next_beat_s = time.monotonic() + 0.2
            msg = self.link.recv_match(type="COMMAND_LONG", blocking=True, timeout=0.05)
            if msg is None:
                continue
            self.commands.append((msg.command, msg.confirmation))
            if msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE and msg.confirmation > 0:
                self.link.mav.command_ack_send(msg.command, ACCEPTED, 0, 0, msg.get_srcSystem(),
                                               msg.get_srcComponent())
                self.link.mav.autopilot_version_send(mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT, 0, 0, 0, 0,
                                                     [0] * 8, [0] * 8, [0] * 8, 0, 0, 0)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.link.close()


def test_qgc_driver_retries_only_what_qgc_retries_and_gives_up_after_its_timeout():
    # GIVEN an autopilot that drops the first REQUEST_MESSAGE and never answers an ARM
    autopilot = SilentAutopilot(port := free_port())
    qgc = None
    try:
        # WHEN QGC connects (REQUEST_MESSAGE AUTOPILOT_VERSION, one of the four retried commands)
        qgc = Px4FlyView(f"udpout:127.0.0.1:{port}")
        # THEN it was sent again after the ACK timeout, confirmation 1 the second time
        requests = [c for c in autopilot.commands if c[0] == mavlink.MAV_CMD_REQUEST_MESSAGE]
        assert requests == [(mavlink.MAV_CMD_REQUEST_MESSAGE, 0), (mavlink.MAV_CMD_REQUEST_MESSAGE, 1)]
        # WHEN it arms, twice while the first ARM is unanswered
        arm = qgc.send_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        again = qgc.send_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        # THEN the second is refused locally, the first ends without a response, and ARM went out once
        assert again.result == LOCAL_REFUSAL
        assert qgc.result_of(arm) == NO_RESPONSE
        qgc.pump(ACK_TIMEOUT_S)
        assert [c for c in autopilot.commands if c[0] == mavlink.MAV_CMD_COMPONENT_ARM_DISARM] == \
            [(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)]
    finally:
        if qgc is not None:
            qgc.close()
        autopilot.close()
