"""The shape every flight mode has, and the navigation state the modes share."""

from __future__ import annotations

from slidequad_fc.events import Event, Severity, StatusText
from slidequad_fc.land_detector import FlightPhase, GroundContact
from slidequad_fc.manual_input import RcLossException
from slidequad_fc.messages import AttitudeSetpoint, HomePosition, TrajectorySetpoint, VehicleState
from slidequad_fc.mission_executor import MissionExecutor
from slidequad_fc.modes.nav_state import NavState
from slidequad_fc.navigation import NavLimits, PathFollower, Vector, within
from slidequad_fc.setpoints import ManualInput

ModeSetpoint = TrajectorySetpoint | AttitudeSetpoint


class Navigation:
    """What the modes share (PX4's navigator): one path follower, so the setpoint is continuous
    across mode changes; the mission executor; home and the landed verdict as the commander last
    saw them; the navigation limits (`limits`: acceptance radii, take-off and landing speeds, the
    cruise before any speed change), which it also hands the mission executor; and the queue of events."""

    def __init__(self, follower: PathFollower, executor: MissionExecutor, events: list[Event],
                 params: dict[str, float]):
        self.follower = follower
        self.executor = executor
        self.home: HomePosition | None = None
        self.landed = True
        self.state: VehicleState | None = None  # the estimate of the last position cycle
        self.sticks: ManualInput | None = None  # the pilot's input in use (None: none, or lost)
        self.sticks_present = False
        self.disarm_request: bool | None = None  # a mode asks the commander to disarm (True: forced)
        self.ground_contact = GroundContact(params)
        self.velocity_xy_valid = True  # the estimator's horizontal velocity is aided (GPS), as last noted
        self._events = events
        self.set_params(params)

    def set_params(self, v: dict[str, float]) -> None:
        self.limits = NavLimits.from_params(v)
        self.executor.limits = self.limits
        self.ground_contact.set_params(v)

    def pressing_on_ground(self, now_us: int, state: VehicleState, setpoint: ModeSetpoint) -> bool:
        """A descent asked for that the ground stops (GroundContact): the mode should rest instead."""
        if isinstance(setpoint, AttitudeSetpoint):
            return False
        asked = setpoint.velocity_ned_mps[2] > 0.1 or setpoint.position_ned_m[2] > state.position_ned_m[2] + 0.3
        return self.ground_contact.update(now_us, state, asked, self.velocity_xy_valid)

    def status(self, severity: Severity, text: str) -> None:
        self._events.append(StatusText(severity, text))

    def at(self, point: Vector, state: VehicleState, horizontal_m: float) -> bool:
        """The vehicle is within `horizontal_m` and the vertical acceptance of `point`."""
        return within(point, state.position_ned_m, horizontal_m, self.limits.altitude_acceptance_m)


class FlightMode:
    """One navigation mode. Subclasses set `state` and override what they do differently.

    The commander calls, in this order over a mode's life: `activate` when it starts flying the
    mode (armed; or `on_arming` when the vehicle arms with it selected), `update` and `setpoint`
    every position cycle while armed, `deactivate` when another mode takes over. A mode selected
    while disarmed is only selected: nothing moves before arming.
    """

    state: NavState
    needs_position = True     # armed, entering needs a valid position estimate
    needs_home = False        # ... and a home
    prevents_arming = False   # PX4's and ArduCopter's modes one may not arm in
    is_hold = False           # selected again, a hold brakes again (stops a reposition)
    is_landing = False        # for the failsafe: the mode already lands
    is_returning = False      # ... or already returns
    needs_offboard_signal = False  # the failsafe watches the offboard stream while it flies
    rc_loss_exception: RcLossException | None = None  # the COM_RCL_EXCEPT bit that exempts it

    def __init__(self, nav: Navigation):
        self.nav = nav

    def set_params(self, v: dict[str, float]) -> None:
        """Re-read this mode's parameters (in flight)."""

    def refusal(self, now_us: int) -> str:
        """Why the mode cannot be entered armed, beyond its declared needs ("" if it can)."""
        return ""

    def arming_refusal(self, now_us: int) -> str:
        """Why the vehicle may not arm with this mode selected ("" if it may)."""
        return "Arming denied: mode not suitable for arming" if self.prevents_arming else ""

    def activate(self, now_us: int) -> None:
        """Start flying the mode (the vehicle is armed)."""

    def on_arming(self, now_us: int) -> NavState | None:
        """The vehicle armed with this mode selected (the follower stands where the vehicle is); a
        state to select instead when the mode cannot start (None: it started)."""
        return None

    def deactivate(self) -> None:
        """Another mode takes over."""

    def update(self, now_us: int, state: VehicleState) -> NavState | None:
        """Progress; a state to hand over to when the mode is done (None: stay)."""
        return None

    def wants_flight(self) -> bool:
        """Whether the mode needs the vehicle off the ground (else a landed vehicle rests)."""
        return False

    def flight_phase(self) -> FlightPhase:
        return FlightPhase.CRUISE

    def setpoint(self, now_us: int, state: VehicleState) -> ModeSetpoint:
        """What the position loop flies now: the follower's setpoint, or rest on the ground."""
        follower = self.nav.follower
        if self.nav.landed and not self.wants_flight():
            return follower.rest_on_ground(now_us, state)
        return follower.update(now_us, state)
