"""The simulated world: the truth model of the sliding-arm vehicle and the hardware that measures it.

Owns the plant (6-DOF rigid body with two sliding arms, rotors, arm servos, ground contact) and its
compiled copy, the sensor models, the battery, the truth feed used to reproduce the paper, and the HAL
(the boundary where the firmware reads a truth sample and writes the actuator command).

May import: `slidequad_fc` only (its frames, messages, airframe, parameters). Knows nothing of time
pacing, of the scheduler or of MAVLink.
"""
