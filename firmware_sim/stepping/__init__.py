"""Stepped mode: a vehicle whose simulated time moves only when a test tells it to (docs/timing.md).

Owns the in-process API (`SteppedVehicle`: run for T, run until a condition, pause), the named
conditions a step may wait for (`conditions`), and the control channel a test in another process
drives it through (`control`: one JSON request a line over loopback TCP, `slidequad-sitl --stepped`).

May import: `firmware_sim.sitl` and everything below it, and `slidequad_fc`. Never the ground station.
"""
