"""A toy vehicle and a flight harness for flying the commander end to end in pure Python.

The toy is not the plant: a point mass whose acceleration is what a position loop would demand
(PD on the setpoint error plus the acceleration feed-forward, clamped like position_control:
vertical to +-MPC_ACC_Z_MAX, horizontal to a tilt limit), resting on a flat ground at down = 0.
Its thrust is m (g - a_down), what the real loop would command, so the real LandDetector sees in
these flights what it would see on the vehicle. Yaw follows the setpoint at once.
"""

from __future__ import annotations

import math

from slidequad_fc import (cascade, commander, failsafe, geofence, land_detector, manual_input, navigation, position_control,
                          stick_shaping)
from slidequad_fc.commander import Commander
from slidequad_fc.modes import follow, guided, offboard, orbit, rtl, takeoff
from slidequad_fc.events import Event, MissionItemReached
from slidequad_fc.geodesy import GeodeticPoint, LocalProjection
from slidequad_fc.land_detector import LandDetector
from slidequad_fc.messages import EstimatorStatus, TrajectorySetpoint, VehicleState
from slidequad_fc.mission_items import DEG_E7_PER_DEG, LOCAL_UNITS_PER_M, MissionItem, MissionStore
from slidequad_fc.params import ParamStore
from pymavlink.dialects.v20 import common as mavlink

G = 9.80665
MASS_KG = 1.56
HOME = GeodeticPoint(47.397742, 8.545594, 488.0)
VALID = EstimatorStatus(0, True, True, True, True, True, True)
NAN = math.nan


def params(**overrides) -> dict[str, float]:
    store = ParamStore(navigation.PARAMS + takeoff.PARAMS + rtl.PARAMS + offboard.PARAMS + commander.PARAMS
                       + failsafe.PARAMS + cascade.PARAMS + manual_input.PARAMS + stick_shaping.PARAMS + land_detector.PARAMS
                       + position_control.PARAMS + follow.PARAMS + orbit.PARAMS + geofence.PARAMS + guided.PARAMS)
    for name, value in overrides.items():
        store.set(name, value)
    return store.values()


class ToyVehicle:
    def __init__(self, position=(0.0, 0.0, 0.0), kp_xy=4.0, kd_xy=4.0, kp_z=6.0, kd_z=5.0,
                 acc_xy_max_mps2=G * math.tan(math.radians(30.0)), acc_z_max_mps2=6.0):
        self.position = list(position)
        self.velocity = [0.0, 0.0, 0.0]
        self.yaw_rad = 0.0
        self.gains = (kp_xy, kd_xy, kp_z, kd_z)
        self.acc_xy_max_mps2 = acc_xy_max_mps2
        self.acc_z_max_mps2 = acc_z_max_mps2
        self.thrust_n = 0.0

    def state(self, now_us: int) -> VehicleState:
        return VehicleState(now_us, tuple(self.position), tuple(self.velocity), (1.0, 0.0, 0.0, 0.0),
                            (0.0, 0.0, 0.0), 0.0, 0.0, self.yaw_rad)

    def step(self, setpoint: TrajectorySetpoint | None, dt_s: float) -> None:
        if setpoint is None:  # disarmed: rotors stopped
            acc = [0.0, 0.0, G]
            self.thrust_n = 0.0
        else:
            kp_xy, kd_xy, kp_z, kd_z = self.gains
            acc = [setpoint.acceleration_ned_mps2[k]
                   + (kp_xy if k < 2 else kp_z) * (setpoint.position_ned_m[k] - self.position[k])
                   + (kd_xy if k < 2 else kd_z) * (setpoint.velocity_ned_mps[k] - self.velocity[k])
                   for k in range(3)]
            acc[2] = max(-self.acc_z_max_mps2, min(self.acc_z_max_mps2, acc[2]))
            norm_xy = math.hypot(acc[0], acc[1])
            if norm_xy > self.acc_xy_max_mps2:
                acc[0], acc[1] = (a * self.acc_xy_max_mps2 / norm_xy for a in acc[:2])
            self.thrust_n = MASS_KG * (G - acc[2])
            self.yaw_rad = setpoint.yaw_rad
        for k in range(3):
            self.velocity[k] += acc[k] * dt_s
            self.position[k] += self.velocity[k] * dt_s
        if self.position[2] >= 0.0:  # the ground holds it up and stops it
            self.position[2] = 0.0
            self.velocity = [0.0, 0.0, min(0.0, self.velocity[2])]


class Flight:
    """The commander, the real land detector and a toy vehicle, stepped together at `rate_hz`."""

    def __init__(self, store: MissionStore | None = None, rate_hz: int = 50, vehicle: ToyVehicle | None = None,
                 **overrides):
        self.values = params(**overrides)
        self.store = store if store is not None else MissionStore()
        self.commander = Commander(self.values, HOME, self.store)
        self.detector = LandDetector(self.values)
        self.vehicle = vehicle or ToyVehicle()
        self.dt_us = 1_000_000 // rate_hz
        self.now_us = 0
        self.events: list[Event] = []
        self.event_times_s: list[float] = []  # when each event was drained, parallel to `events`
        self.trace: list[tuple[float, VehicleState, TrajectorySetpoint | None]] = []

    @property
    def state(self) -> VehicleState:
        return self.vehicle.state(self.now_us)

    @property
    def t_s(self) -> float:
        return self.now_us * 1e-6

    def step(self) -> None:
        state = self.state
        landed = self.detector.update(self.now_us, state, self.commander.armed, self.vehicle.thrust_n, MASS_KG * G)
        setpoint = self.commander.update(self.now_us, state, landed)
        self._drain()
        self.trace.append((self.t_s, state, setpoint))
        self.vehicle.step(setpoint, self.dt_us * 1e-6)
        self.now_us += self.dt_us

    def run(self, seconds: float, until=None) -> bool:
        """Step for `seconds`, or until `until(self)` is true (then True)."""
        end_us = self.now_us + int(seconds * 1e6)
        while self.now_us < end_us:
            self.step()
            if until is not None and until(self):
                return True
        return False

    def arm(self):
        return self.commander.arm(self.now_us, self.state, VALID)

    def kinds(self, kind: type) -> list[Event]:
        """The events of type `kind` so far, including those of commands given since the last step."""
        self._drain()
        return [e for e in self.events if isinstance(e, kind)]

    def times(self, kind: type) -> list[float]:
        self._drain()
        return [t for t, e in zip(self.event_times_s, self.events) if isinstance(e, kind)]

    def _drain(self) -> None:
        events = self.commander.pop_events()
        self.events.extend(events)
        self.event_times_s.extend([self.t_s] * len(events))

    def reached(self) -> list[int]:
        return [e.seq for e in self.kinds(MissionItemReached)]

    def disarmed(self) -> bool:
        return not self.commander.armed


# ---------------------------------------------------------------------- mission items
_PROJECTION = LocalProjection(HOME)


def global_item(seq: int, command: int, north_m: float = 0.0, east_m: float = 0.0, alt_m: float = 0.0,
                params=(0.0, 0.0, 0.0, NAN), frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) -> MissionItem:
    """An item at north/east metres of HOME; `alt_m` relative to home, or AMSL for GLOBAL(_INT) frames."""
    point = _PROJECTION.to_geodetic(north_m, east_m, 0.0)
    return MissionItem(seq, frame, command, 0, 1, *params, round(point.lat_deg * DEG_E7_PER_DEG),
                       round(point.lon_deg * DEG_E7_PER_DEG), alt_m)


def waypoint(seq: int, north_m: float, east_m: float, alt_m: float, hold_s: float = 0.0, radius_m: float = 0.0,
             yaw_deg: float = NAN) -> MissionItem:
    return global_item(seq, mavlink.MAV_CMD_NAV_WAYPOINT, north_m, east_m, alt_m, (hold_s, radius_m, 0.0, yaw_deg))


def local_item(seq: int, command: int, north_m: float, east_m: float, down_m: float,
               params=(0.0, 0.0, 0.0, NAN)) -> MissionItem:
    return MissionItem(seq, mavlink.MAV_FRAME_LOCAL_NED, command, 0, 1, *params, round(north_m * LOCAL_UNITS_PER_M),
                       round(east_m * LOCAL_UNITS_PER_M), down_m)


def do_item(seq: int, command: int, param1: float, param2: float, param3: float = 0.0) -> MissionItem:
    return MissionItem(seq, mavlink.MAV_FRAME_MISSION, command, 0, 1, param1, param2, param3, 0.0, 0, 0, 0.0)


def store_with(*items: MissionItem) -> MissionStore:
    store = MissionStore()
    store.replace(mavlink.MAV_MISSION_TYPE_MISSION, items)
    return store
