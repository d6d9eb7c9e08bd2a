"""Flight logs written while the vehicle runs: the MAVLink telemetry log (`.tlog`), the truth log, and
the autopilot's onboard log in its profile's format (ULog `.ulg` for px4, DataFlash `.BIN` for ardupilot).

May import: `firmware_sim.runtime`, `firmware_sim.sim` and `slidequad_fc`. Never the MAVLink side or
the applications (the link hands the tlog its packets).
"""
