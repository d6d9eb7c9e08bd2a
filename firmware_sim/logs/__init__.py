"""Flight logs written while the vehicle runs: the MAVLink telemetry log (`.tlog`) and the truth log.

May import: `firmware_sim.runtime`, `firmware_sim.sim` and `slidequad_fc`. Never the MAVLink side or
the applications (the link hands the tlog its packets).
"""
