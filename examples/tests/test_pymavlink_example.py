"""A pymavlink ground station's test against both autopilot profiles: the vehicle says who it is,
where home is, arms on command and disarms again; time is the vehicle's (SYSTEM_TIME)."""

from pymavlink import mavutil

AUTOPILOT = {"px4": mavutil.mavlink.MAV_AUTOPILOT_PX4, "ardupilot": mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA}
ARMED = mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def _command(master, command, *params):
    master.mav.command_long_send(master.target_system, master.target_component, command, 0,
                                 *params, *[0.0] * (7 - len(params)))
    ack = master.recv_match(type="COMMAND_ACK", blocking=True, timeout=10,
                            condition=f"COMMAND_ACK.command=={command}")
    assert ack is not None, f"no COMMAND_ACK for {command}"
    return ack.result


def _heartbeat(master, armed: bool, timeout_s: float = 20.0):
    """The first autopilot HEARTBEAT whose armed flag is `armed` (bounded)."""
    for _ in range(int(timeout_s * 10)):
        beat = master.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1)
        if beat is not None and beat.get_srcComponent() == 1 and bool(beat.base_mode & ARMED) == armed:
            return beat
    raise AssertionError(f"no HEARTBEAT with armed={armed} within {timeout_s} s")


def test_the_vehicle_arms_and_disarms_on_command(slidequad_profile_vehicle, slidequad_profile):
    master = mavutil.mavlink_connection(slidequad_profile_vehicle.pymavlink_url, source_system=255)
    try:
        beat = master.wait_heartbeat(timeout=30)
        assert beat is not None and beat.autopilot == AUTOPILOT[slidequad_profile]
        home = master.recv_match(type="HOME_POSITION", blocking=True, timeout=30)
        assert home is not None and abs(home.latitude / 1e7 - 47.397742) < 1e-4
        started = master.recv_match(type="SYSTEM_TIME", blocking=True, timeout=10).time_boot_ms

        assert _command(master, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavutil.mavlink.MAV_RESULT_ACCEPTED
        _heartbeat(master, armed=True)
        assert _command(master, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavutil.mavlink.MAV_RESULT_ACCEPTED
        _heartbeat(master, armed=False)

        later = master.recv_match(type="SYSTEM_TIME", blocking=True, timeout=10).time_boot_ms
        assert later > started  # the vehicle's clock (simulated time) moved on, whatever the speed-up
    finally:
        master.close()
