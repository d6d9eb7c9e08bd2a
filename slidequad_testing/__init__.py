"""The test kit for ground-station developers: slidequad vehicles for a test, started from Python or
pytest, on free loopback ports, each ready before the test talks to it, stopped after, logs kept.

It runs `slidequad-sitl` as a child process and talks to it over MAVLink only, like the ground
station under test; the flight stack is never imported here. Rooms: `options` (what is asked),
`ports` and `links` (where clients connect), `process` (the child process), `watch` (the kit's own
listener), `readiness` (when a vehicle is ready), `logs` (where its logs are), `vehicle` (all of it
for one run), `registry` (none left running), `plugin` (the pytest plugin). See docs/testing.md.
"""

from slidequad_testing.links import FREE, LinkRequest
from slidequad_testing.logs import VehicleLogs
from slidequad_testing.options import PROFILES, OptionsError, VehicleOptions
from slidequad_testing.ports import PortInUseError, free_port
from slidequad_testing.process import VehicleProcess, VehicleProcessError
from slidequad_testing.readiness import VehicleNotReady
from slidequad_testing.vehicle import Member, Vehicle, start_swarm, start_vehicle
from slidequad_testing.watch import StatusText

__all__ = ["FREE", "LinkRequest", "Member", "OptionsError", "PROFILES", "PortInUseError", "StatusText", "Vehicle",
           "VehicleLogs", "VehicleNotReady", "VehicleOptions", "VehicleProcess", "VehicleProcessError", "free_port",
           "start_swarm", "start_vehicle"]
