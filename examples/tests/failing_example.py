"""Fails on purpose (run only by name, see pytest.ini): its report shows what the plugin attaches to
a failing test, the vehicle's log paths, its last STATUSTEXTs and the tail of its output."""

import pytest
from pymavlink import mavutil

ARMED = mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED


@pytest.mark.slidequad(params={"COM_DISARM_PRFLT": 2.0})
def test_expects_the_vehicle_to_stay_armed_without_taking_off(slidequad_vehicle):
    master = mavutil.mavlink_connection(slidequad_vehicle.pymavlink_url, source_system=255)
    try:
        master.wait_heartbeat(timeout=30)
        master.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        armed = [bool(beat.base_mode & ARMED) for beat in
                 (master.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0) for _ in range(40))
                 if beat is not None and beat.get_srcComponent() == 1]
    finally:
        master.close()
    # PX4 disarms a vehicle that does not take off within COM_DISARM_PRFLT (and says so): this fails
    assert armed[-1], f"armed states seen: {armed}"
