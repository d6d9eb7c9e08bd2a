"""Typed topics between tasks (uORB-like): publish the latest message, subscribers see what is new.

Topic names and their message types are declared once in `TOPICS`, so a typo or a wrong type
fails at once instead of silently.
"""

from __future__ import annotations

from slidequad_fc import messages as m

TOPICS: dict[str, type] = {
    "sensor_imu": m.SensorImu,
    "sensor_gps": m.SensorGps,
    "sensor_baro": m.SensorBaro,
    "sensor_mag": m.SensorMag,
    "arm_state": m.ArmState,
    "vehicle_state": m.VehicleState,              # the estimator's output
    "vehicle_state_groundtruth": m.VehicleState,  # the plant's truth, for logs and tests
    "control_state": m.VehicleState,              # what the controller flies on: estimate or truth feed
    "estimator_status": m.EstimatorStatus,
    "mass_properties": m.MassProperties,
    "trajectory_setpoint": m.TrajectorySetpoint,
    "attitude_setpoint": m.AttitudeSetpoint,
    "actuator_command": m.ActuatorCommand,
    "vehicle_status": m.VehicleStatus,
    "battery": m.BatteryState,
    "health_report": m.HealthReport,              # the health and arming checks' verdict
    "parameter_update": m.ParameterUpdate,        # the parameter store changed: owners re-read theirs
}


class Bus:
    """The latest message of every topic, with a generation count per topic."""

    def __init__(self):
        self._latest: dict[str, object] = dict.fromkeys(TOPICS)
        self._generation: dict[str, int] = dict.fromkeys(TOPICS, 0)

    def publish(self, topic: str, message) -> None:
        expected = TOPICS[topic]
        if type(message) is not expected:
            raise TypeError(f"topic {topic!r} carries {expected.__name__}, not {type(message).__name__}")
        self._latest[topic] = message
        self._generation[topic] += 1

    def latest(self, topic: str):
        """The last message published on `topic` (None before the first)."""
        return self._latest[topic]

    def generation(self, topic: str) -> int:
        return self._generation[topic]

    def subscribe(self, topic: str) -> "Subscription":
        if topic not in TOPICS:
            raise KeyError(f"unknown topic {topic!r}")
        return Subscription(self, topic)


class Subscription:
    """`update()` returns the latest message if it is new to this subscriber, else None."""

    __slots__ = ("_bus", "_topic", "_seen")

    def __init__(self, bus: Bus, topic: str):
        self._bus, self._topic, self._seen = bus, topic, 0

    def update(self):
        generation = self._bus._generation[self._topic]
        if generation == self._seen:
            return None
        self._seen = generation
        return self._bus._latest[self._topic]
