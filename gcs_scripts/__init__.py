"""The ground-station side: `slidequad-gcs` and the scripts behind it (fly, test, params, plots).

Talks to a vehicle over MAVLink only, as any ground station would, so it works against this
emulator, PX4 SITL or ArduPilot SITL alike. May import: nothing of `firmware_sim` or `slidequad_fc`
(`tests/test_architecture.py` checks).
"""
