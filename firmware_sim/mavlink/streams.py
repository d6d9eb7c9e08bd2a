"""Which telemetry message goes out how often, per endpoint (PX4's per-link stream table).

Defaults follow PX4 SITL: the GCS link in its NORMAL mode, the API link in its ONBOARD mode, the
payload link in ONBOARD mode within its 4000 B/s (`fit_to_data_rate`) and the gimbal link in its
GIMBAL mode (PX4's configure_streams_to_default and `mavlink start -r`), plus this airframe's own
messages. A rate of 0 is a stream the link carries but does not send until asked (PX4's streams
outside the mode's list: HIL_STATE_QUATERNION, the ground truth MAVSDK's `set_rate_ground_truth`
asks for; SCALED_IMU, which PX4 streams on its USB CONFIG link only). SET_MESSAGE_INTERVAL and
REQUEST_DATA_STREAM change a link's table at run time.

Intervals run on simulated time (a stream at 10 Hz is 10 per simulated second, like the data it
carries), except that HEARTBEAT's also holds on the wall clock, capped at HEARTBEAT_WALL_MAX_US:
ground stations declare a link lost after about 3 s of their own time without one, so a vehicle
whose simulated time runs slow must still beat at least once a wall second.
"""

from __future__ import annotations

import heapq

from pymavlink.dialects.v20 import common as mavlink
from pymavlink.dialects.v20 import development

from firmware_sim.mavlink.standard_modes import CURRENT_MODE_ID

US_PER_S = 1_000_000
MAX_RATE_HZ = 200  # the fastest a stream may be set to (the transmit task runs at 250 Hz)
HEARTBEAT_ID = mavlink.MAVLINK_MSG_ID_HEARTBEAT
HEARTBEAT_WALL_MAX_US = 1_000_000  # the longest wall-clock gap between heartbeats
NEVER_US = 1 << 62  # a due time no clock reaches
_AT_ONCE_US = -1  # the due time of a stream just (re)started: the next `due` sends it and sets its phase

# ACTUATOR_OUTPUT_STATUS carries the outputs' pulse widths [us] (px4 profile) or rotor speeds [rad/s] and
# arm displacements [m] (the others); NAMED_VALUE_FLOAT carries the arm displacements, the mass
# properties and the rotor speeds under the names in firmware_sim.mavlink.telemetry.
NAMED_VALUES_ID = mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT

_COMMON_GCS = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 15.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 1.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    mavlink.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 0.5,
    mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 2.0,
    NAMED_VALUES_ID: 1.0,
    CURRENT_MODE_ID: 0.5,  # the spec's nominal rate; also sent at every mode change
    mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 1.5,  # PX4's NORMAL link
    mavlink.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: 1.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET: 2.0,
    mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION: 0.0,
    mavlink.MAVLINK_MSG_ID_SCALED_IMU: 0.0,
    mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: 0.0,
    mavlink.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS: 2.0,  # PX4's NORMAL link; sent only while orbiting
    mavlink.MAVLINK_MSG_ID_FENCE_STATUS: 1.0,  # ArduPilot's extended status; sent only with its fence enabled
}

_COMMON_API = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 100.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 1.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 10.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    mavlink.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 10.0,
    NAMED_VALUES_ID: 5.0,
    CURRENT_MODE_ID: 0.5,
    mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0,  # PX4's ONBOARD link
    mavlink.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: 10.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
    mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION: 0.0,
    mavlink.MAVLINK_MSG_ID_SCALED_IMU: 0.0,
    mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
    mavlink.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS: 5.0,  # PX4's ONBOARD link
    mavlink.MAVLINK_MSG_ID_FENCE_STATUS: 1.0,
}

PAYLOAD_DATA_RATE_BPS = 4000  # px4-rc.mavlink: `mavlink start ... -r 4000 -f -m onboard` (the camera link)
MAVLINK2_OVERHEAD_BYTES = 12  # header and checksum around the payload (unsigned)
MIN_RATE_MULT = 0.05  # PX4 never scales a link's streams below 5 %
NAMED_VALUES_PER_STREAM = 13  # NAMED_VALUE_FLOATs per release of that stream (telemetry.NAMED_VALUES)


def packet_bytes(msg_id: int) -> int:
    """The largest MAVLink 2 packet of `msg_id` (every extension field; PX4's get_size)."""
    size = development.mavlink_map[msg_id].unpacker.size + MAVLINK2_OVERHEAD_BYTES
    return size * NAMED_VALUES_PER_STREAM if msg_id == NAMED_VALUES_ID else size


def fit_to_data_rate(rates_hz: dict[int, float], data_rate_bps: int) -> dict[int, float]:
    """`rates_hz` on a link of `data_rate_bps` bytes per second, as PX4 scales a link's streams
    (update_rate_mult): HEARTBEAT keeps its rate, every other stream is multiplied by the one
    factor that makes their bytes fit what is left, at most 1 and at least MIN_RATE_MULT."""
    constant = packet_bytes(HEARTBEAT_ID) * rates_hz.get(HEARTBEAT_ID, 0.0)
    scaled = sum(packet_bytes(msg_id) * hz for msg_id, hz in rates_hz.items() if msg_id != HEARTBEAT_ID)
    mult = min(1.0, max(MIN_RATE_MULT, (data_rate_bps - constant) / scaled)) if scaled > 0 else 1.0
    return {msg_id: hz if msg_id == HEARTBEAT_ID else hz * mult for msg_id, hz in rates_hz.items()}


# PX4's GIMBAL mode: the autopilot's state for a gimbal device (GIMBAL_DEVICE_SET_ATTITUDE and
# GIMBAL_MANAGER_SET_PITCHYAW go out only under a gimbal manager, which this vehicle has not);
# the other streams are there to be asked for
_GIMBAL = {**{msg_id: 0.0 for msg_id in _COMMON_API}, mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
           mavlink.MAVLINK_MSG_ID_AUTOPILOT_STATE_FOR_GIMBAL_DEVICE: 20.0}

DEFAULT_RATES_HZ = {"gcs": _COMMON_GCS, "api": _COMMON_API,
                    "payload": fit_to_data_rate(_COMMON_API, PAYLOAD_DATA_RATE_BPS), "gimbal": _GIMBAL}

# ArduPilot's stream groups, for REQUEST_DATA_STREAM (MAVProxy asks for MAV_DATA_STREAM_ALL); this
# airframe's own messages keep their rates (nine NAMED_VALUE_FLOATs at a GCS's "all streams" rate
# would flood it)
DATA_STREAM_GROUPS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: (mavlink.MAVLINK_MSG_ID_SYS_STATUS, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
                                              mavlink.MAVLINK_MSG_ID_MISSION_CURRENT,
                                              mavlink.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT,
                                              mavlink.MAVLINK_MSG_ID_FENCE_STATUS),
    mavlink.MAV_DATA_STREAM_POSITION: (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                       mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    mavlink.MAV_DATA_STREAM_EXTRA1: (mavlink.MAVLINK_MSG_ID_ATTITUDE,),
    mavlink.MAV_DATA_STREAM_RC_CHANNELS: (mavlink.MAVLINK_MSG_ID_RC_CHANNELS,),
    mavlink.MAV_DATA_STREAM_EXTRA2: (mavlink.MAVLINK_MSG_ID_VFR_HUD,),
    mavlink.MAV_DATA_STREAM_EXTRA3: (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, mavlink.MAVLINK_MSG_ID_BATTERY_STATUS),
}
DATA_STREAM_GROUPS[mavlink.MAV_DATA_STREAM_ALL] = tuple(
    sorted({m for group in DATA_STREAM_GROUPS.values() for m in group}))


class StreamTable:
    """Intervals [us] of the messages one endpoint streams, and when each is next due.

    A heap of (due time, message id), so `due` costs nothing when nothing is due; `next_due_us`
    (simulated) and `next_wall_due_us` (the heartbeat's wall-clock deadline) say when it next will,
    `heartbeat_due_us` when the heartbeat next is (simulated).
    """

    def __init__(self, defaults_hz: dict[int, float]):
        # None: a stream that is off until asked for (a default rate of 0)
        self._defaults_us = {msg_id: round(US_PER_S / hz) if hz > 0 else None for msg_id, hz in defaults_hz.items()}
        self._interval_us = {msg_id: us for msg_id, us in self._defaults_us.items() if us is not None}
        self._heap = [(_AT_ONCE_US, msg_id) for msg_id in sorted(self._interval_us)]
        self._heartbeat_wall_due_us = _AT_ONCE_US
        self.heartbeat_due_us = _AT_ONCE_US if HEARTBEAT_ID in self._interval_us else NEVER_US  # simulated
        self._update_next()

    def supports(self, msg_id: int) -> bool:
        return msg_id in self._defaults_us

    def interval_us(self, msg_id: int) -> int:
        """Current interval; -1 when the message is off (MESSAGE_INTERVAL's convention)."""
        return self._interval_us.get(msg_id, -1)

    def set_interval(self, msg_id: int, interval_us: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics: 0 restores the default (off for a stream sent only on
        request), -1 stops it; False if unknown."""
        if not self.supports(msg_id):
            return False
        if interval_us < 0 or (interval_us == 0 and self._defaults_us[msg_id] is None):
            self._interval_us.pop(msg_id, None)
            self._reschedule(msg_id, None)
        else:
            self._interval_us[msg_id] = self._defaults_us[msg_id] if interval_us == 0 \
                else max(int(interval_us), US_PER_S // MAX_RATE_HZ)
            self._reschedule(msg_id, _AT_ONCE_US)  # due at once at the new rate
            if msg_id == HEARTBEAT_ID:
                self._heartbeat_wall_due_us = _AT_ONCE_US
        self._update_next()
        return True

    def set_rate_hz(self, msg_id: int, rate_hz: float) -> bool:
        return self.set_interval(msg_id, -1 if rate_hz <= 0 else US_PER_S / rate_hz)

    def due(self, now_us: int, wall_us: int) -> list[int]:
        """The messages to send now; each is then scheduled one interval on (no catch-up bursts).

        `now_us` is simulated time, `wall_us` the wall clock (for the heartbeat's deadline only).
        """
        ready = []
        heap, intervals = self._heap, self._interval_us
        while heap and heap[0][0] <= now_us:
            due_us, msg_id = heap[0]
            interval = intervals[msg_id]
            if due_us == _AT_ONCE_US or now_us - due_us >= interval:
                due_us = now_us  # a new stream, or after a stall: restart the phase
            heapq.heapreplace(heap, (due_us + interval, msg_id))
            ready.append(msg_id)
            if msg_id == HEARTBEAT_ID:
                self.heartbeat_due_us = due_us + interval
        heartbeat_us = intervals.get(HEARTBEAT_ID)
        if heartbeat_us is not None and (HEARTBEAT_ID in ready or wall_us >= self._heartbeat_wall_due_us):
            if HEARTBEAT_ID not in ready:  # simulated time runs slow: beat now, and count on from here
                ready.append(HEARTBEAT_ID)
                self._reschedule(HEARTBEAT_ID, now_us + heartbeat_us)
            self._heartbeat_wall_due_us = wall_us + min(heartbeat_us, HEARTBEAT_WALL_MAX_US)
        self._update_next()
        return ready

    def _reschedule(self, msg_id: int, due_us: int | None) -> None:
        """Give `msg_id` a new due time (None: none, it is off)."""
        heap = [entry for entry in self._heap if entry[1] != msg_id]
        if due_us is not None:
            heap.append((due_us, msg_id))
        if msg_id == HEARTBEAT_ID:
            self.heartbeat_due_us = NEVER_US if due_us is None else due_us
        heapq.heapify(heap)
        self._heap = heap

    def _update_next(self) -> None:
        self.next_due_us = self._heap[0][0] if self._heap else NEVER_US
        self.next_wall_due_us = self._heartbeat_wall_due_us if HEARTBEAT_ID in self._interval_us else NEVER_US
