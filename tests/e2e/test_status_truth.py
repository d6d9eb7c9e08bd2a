"""SYS_STATUS and ESTIMATOR_STATUS as a pymavlink ground station reads them from a running `slidequad-sitl`:
healthy at rest, a sensor fault and a GPS glitch injected with PARAM_SET, arming refused with PX4's texts."""

from __future__ import annotations

import math
import time

from conftest import E2E_SPEEDUP, free_port

from gcs_scripts import mission_client as mc
from gcs_scripts import param_client
from gcs_scripts.status_text import StatusTextJoiner

mavlink = mc.mavlink
BARO = mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK


def _set(master, name: str, value: float) -> None:
    """PARAM_SET in the parameter's own type (the SIM_*_FAIL switches are INT32), until echoed."""
    assert param_client.set(master, name, value, timeout_s=5.0) == value


def _arm_replies(master, seconds: float = 1.5) -> tuple[int, list[str]]:
    """Send ARM once; the ACK's result and the STATUSTEXTs seen within `seconds` of wall time."""
    master.mav.command_long_send(master.target_system, master.target_component,
                                 mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    result, texts, joiner = None, [], StatusTextJoiner()
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        msg = master.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.2)
        if msg is None or not mc.from_target(master, msg):
            continue
        if msg.get_type() == "COMMAND_ACK" and msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            result = msg.result
        elif msg.get_type() == "STATUSTEXT" and (text := joiner.feed(msg)) is not None:
            texts.append(text)
    return result, texts


def test_a_ground_station_reads_truthful_health_and_estimator_status(sitl_process):
    port = free_port()
    sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}"])
    master = mc.connect(f"udpout:127.0.0.1:{port}")
    try:
        # GIVEN the vehicle at rest once its estimate has converged
        mc.recv(master, "SYS_STATUS", 60.0, lambda m: m.onboard_control_sensors_health & PREARM)
        status = mc.recv(master, "ESTIMATOR_STATUS", 5.0)
        # THEN the innovation test ratios are real and small, the accuracies real
        for ratio in (status.vel_ratio, status.pos_horiz_ratio, status.pos_vert_ratio, status.mag_ratio):
            assert 0.0 < ratio < 0.5
        assert 0.0 < status.pos_horiz_accuracy < 0.5 and not status.flags & mavlink.ESTIMATOR_GPS_GLITCH
        # WHEN the barometer fails (PARAM_SET SIM_BARO_FAIL)
        _set(master, "SIM_BARO_FAIL", 1.0)
        sys_status = mc.recv(master, "SYS_STATUS", 15.0, lambda m: not m.onboard_control_sensors_health & BARO)
        # THEN SYS_STATUS shows it present, enabled, unhealthy, and not ready to arm
        assert sys_status.onboard_control_sensors_present & BARO and sys_status.onboard_control_sensors_enabled & BARO
        assert not sys_status.onboard_control_sensors_health & PREARM
        # AND arming is refused with PX4's two texts
        result, texts = _arm_replies(master)
        assert result == mavlink.MAV_RESULT_DENIED or result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED, result
        assert "Preflight Fail: No valid data from Baro 0" in texts, texts
        # (51 characters: two chunks, joined again)
        assert "Arming denied: Resolve system health failures first" in texts, texts
        # WHEN it is cleared THEN the vehicle is healthy again
        _set(master, "SIM_BARO_FAIL", 0.0)
        mc.recv(master, "SYS_STATUS", 30.0, lambda m: m.onboard_control_sensors_health & (BARO | PREARM)
                == BARO | PREARM)
        # WHEN every fix jumps 30 m east THEN the position ratio passes one and GPS_GLITCH is set
        _set(master, "SIM_GPS_GLITCH_E", 30.0)
        glitch = mc.recv(master, "ESTIMATOR_STATUS", 15.0, lambda m: m.flags & mavlink.ESTIMATOR_GPS_GLITCH)
        assert glitch.pos_horiz_ratio > 1.0 and math.isfinite(glitch.pos_horiz_ratio)
        _set(master, "SIM_GPS_GLITCH_E", 0.0)
        mc.recv(master, "ESTIMATOR_STATUS", 30.0, lambda m: not m.flags & mavlink.ESTIMATOR_GPS_GLITCH
                and m.pos_horiz_ratio < 0.5)
    finally:
        master.close()
