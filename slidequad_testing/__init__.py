"""The test kit for ground-station developers: slidequad vehicles for a test, started from Python or
pytest, on free loopback ports, each ready before the test talks to it, stopped after, logs kept.

It runs `slidequad-sitl` as a child process and talks to it over MAVLink only, like the ground
station under test; the flight stack is never imported here. Rooms: `options` (what is asked),
`ports` and `links` (where clients connect), `process` (the child process), `watch` (the kit's own
listener), `readiness` (when a vehicle is ready), `logs` (where its logs are), `vehicle` (all of it
for one run), `registry` (none left running), `plugin` (the pytest plugin). See docs/testing.md.
"""

from importlib import import_module

# name -> module: imported on first use (PEP 562), so that the plugin, which pytest loads in every run
# of an environment where slidequad is installed, does not load pymavlink until a vehicle is asked for
_EXPORTS = {
    "FREE": "links", "LinkRequest": "links", "VehicleLogs": "logs", "PROFILES": "options", "OptionsError": "options",
    "VehicleOptions": "options", "PortInUseError": "ports", "free_port": "ports", "VehicleProcess": "process",
    "VehicleProcessError": "process", "VehicleNotReady": "readiness", "Member": "vehicle", "Vehicle": "vehicle",
    "start_swarm": "vehicle", "start_vehicle": "vehicle", "StatusText": "watch",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"slidequad_testing.{_EXPORTS[name]}"), name)
