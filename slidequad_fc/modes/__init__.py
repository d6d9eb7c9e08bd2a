"""The flight modes, one module each, all of one shape (PX4's navigator modes).

A mode is an object the commander switches to: `activate` when it starts flying it (armed),
`on_arming` when the vehicle arms with it selected, `update` once per position cycle to make
progress (it may hand over to another mode, as takeoff does to hold), `setpoint` for what the
position loop flies, and `deactivate` when another mode takes over. What a mode needs before it
can be entered (`needs_position`, `needs_home`, `refusal`) and whether one may arm in it
(`prevents_arming`) are declared on its class, so the commander's checks read them instead of
naming modes.

The modes share one `Navigation` (base.py): the path follower that makes the setpoint, the
mission executor, home and the landed verdict, and the status texts. So the setpoint is
continuous across a mode change whatever the two modes are.

The commander (slidequad_fc/commander.py) keeps what is not a mode: arming, home, mode
selection and failsafe arbitration.
"""

from slidequad_fc.modes.base import FlightMode, Navigation
from slidequad_fc.modes.nav_state import NO_HOME, NO_MISSION, REQUIRES_POSITION, NavState

__all__ = ["FlightMode", "Navigation", "NavState", "NO_HOME", "NO_MISSION", "REQUIRES_POSITION"]
