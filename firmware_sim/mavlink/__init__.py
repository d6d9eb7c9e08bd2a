"""The vehicle's MAVLink side: transport, protocol servers and telemetry, as two scheduled tasks.

Owns every byte on the wire (through pymavlink): the UDP/TCP link, command, mission and parameter
microservices, stream tables and the telemetry builders, the autopilot profiles (PX4 / ArduPilot) and
the mapping of the flight code's events and states to MAVLink numbers.

May import: `firmware_sim.runtime`, `firmware_sim.sim` and `slidequad_fc`. Never the logs or the applications.
"""
