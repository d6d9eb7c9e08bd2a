"""The board's runtime: how the firmware runs, not what it computes.

Owns the integer-microsecond clocks, the cyclic-executive scheduler, the uORB-like bus, the pacing of
simulated time against the wall clock, the plant runner (who steps the plant, and when), the
output driver (`outputs`: which actuator each output drives), the firmware's task table (`firmware`) and the state file (the emulator's EEPROM).

May import: `firmware_sim.sim` and `slidequad_fc`. Never the MAVLink side, the logs or the applications.
"""
