"""A stepped vehicle driven in-process, MAVLink by pymavlink over loopback: simulated time moves only
when the test says, the link is served while it holds, and the same script flies the same flight."""

from __future__ import annotations

import math
import socket

import pytest

from gcs_scripts import mission_client as mc  # first: it chooses MAVLink 2 before pymavlink loads
from pymavlink import mavutil

from firmware_sim.runtime.pacing import STEPPED
from firmware_sim.sitl import DEFAULT_HOME, LinkConfig, Sitl, SitlConfig
from firmware_sim.stepping.vehicle import CHECK_PERIOD_US, SteppedVehicle

mavlink = mavutil.mavlink
# what a message says that is not simulated: the wall clock at boot (SYSTEM_TIME's Unix time is
# boot time + simulated time) and the CPU load the task timings measure
WALL_FIELDS = {"SYSTEM_TIME": {"time_unix_usec"}, "SYS_STATUS": {"load"}}


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class Gcs:
    """A pymavlink ground station beside a stepped vehicle; `log` holds every message it has read,
    with the simulated time it was read at."""

    def __init__(self, vehicle: SteppedVehicle, port: int):
        self.vehicle = vehicle
        self.master = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        self.log: list[tuple[int, str, dict]] = []

    def read(self) -> list:
        """What the vehicle has sent since the last read (all of it is here: see docs/timing.md)."""
        new = []
        while (msg := self.master.recv_match(blocking=False)) is not None:
            if msg.get_type() == "BAD_DATA":
                continue
            new.append(msg)
            skip = WALL_FIELDS.get(msg.get_type(), ())
            # repr: bit for bit (a float's repr is exact), and NaN equal to NaN
            fields = {k: repr(v) for k, v in msg.to_dict().items() if k not in skip}
            self.log.append((self.vehicle.time_us, msg.get_type(), fields))
        return new

    def ask(self, message, answer: str):
        """Send `message`, let the paused vehicle answer it, and return its answer of type `answer`."""
        self.master.mav.send(message)
        held_us = self.vehicle.time_us
        assert self.vehicle.pause() == held_us
        answers = [m for m in self.read() if m.get_type() == answer]
        assert answers, f"no {answer} to {message.get_type()} while paused: {self.log[-3:]}"
        return answers[0]

    def run_until(self, condition, timeout_s: float) -> bool:
        """Step 0.1 s at a time, reading between steps, until `condition` holds (or `timeout_s`)."""
        end_us = self.vehicle.time_us + int(timeout_s * 1e6)
        while self.vehicle.time_us < end_us:
            met = self.vehicle.run_until(condition, 0.1)
            self.read()
            if met:
                return True
        return False

    def close(self) -> None:
        self.master.close()


def _stepped_vehicle(seed: int = 1) -> tuple[SteppedVehicle, int]:
    port = _free_udp_port()
    config = SitlConfig(timing=STEPPED, seed=seed,
                        link=LinkConfig(default_links=False, listen=(("127.0.0.1", port),)))
    return SteppedVehicle(Sitl(config)), port


def _item(seq: int, command: int, north_m: float, altitude_m: float):
    lat = DEFAULT_HOME.lat_deg + math.degrees(north_m / 6_378_137.0)
    return mavlink.MAVLink_mission_item_int_message(
        1, 1, seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, 0, 1, 0, 0, 0, math.nan,
        int(round(lat * 1e7)), int(round(DEFAULT_HOME.lon_deg * 1e7)), altitude_m, mavlink.MAV_MISSION_TYPE_MISSION)


def _fly_mission() -> list[tuple[int, str, dict]]:
    """Upload take-off / waypoint / land, arm, start, fly until disarmed: every step the test's."""
    vehicle, port = _stepped_vehicle()
    gcs = Gcs(vehicle, port)
    try:
        gcs.master.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert gcs.run_until(lambda v: any(kind == "SYS_STATUS" and int(fields["onboard_control_sensors_health"])
                                           & mavlink.MAV_SYS_STATUS_PREARM_CHECK for _, kind, fields in gcs.log), 30)
        # the upload is answered item by item while the vehicle holds: it takes no simulated time
        upload_at_us = vehicle.time_us
        items = [_item(0, mavlink.MAV_CMD_NAV_TAKEOFF, 0.0, 2.0), _item(1, mavlink.MAV_CMD_NAV_WAYPOINT, 3.0, 2.0),
                 _item(2, mavlink.MAV_CMD_NAV_LAND, 3.0, 0.0)]
        request = gcs.ask(mavlink.MAVLink_mission_count_message(1, 1, len(items), 0), "MISSION_REQUEST_INT")
        for n in range(len(items)):
            assert request.seq == n
            answer = gcs.ask(items[n], "MISSION_ACK" if n == len(items) - 1 else "MISSION_REQUEST_INT")
            request = answer
        assert answer.type == mavlink.MAV_MISSION_ACCEPTED
        assert vehicle.time_us == upload_at_us
        ack = gcs.ask(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0,
                                                           0, 0, 0), "COMMAND_ACK")
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED and vehicle.state()["armed"]
        ack = gcs.ask(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0,
                                                           mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mc.PX4_MAIN_AUTO,
                                                           mc.PX4_SUB_MISSION, 0, 0, 0, 0), "COMMAND_ACK")
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        assert gcs.run_until("item_reached=1", 40)
        assert gcs.run_until("disarmed", 40)
        reached = [int(fields["seq"]) for _, kind, fields in gcs.log if kind == "MISSION_ITEM_REACHED"]
        assert reached == [0, 1, 2] and vehicle.state()["landed"]
        return gcs.log
    finally:
        gcs.close()
        vehicle.close()


def test_a_pymavlink_mission_driven_step_by_step_is_the_same_flight_message_for_message():
    # GIVEN the same script of steps and messages, run twice on fresh vehicles of the same seed
    first, second = _fly_mission(), _fly_mission()
    # THEN the ground station read the same messages, with the same contents, at the same simulated times
    assert len(first) > 500
    assert [entry[:2] for entry in first] == [entry[:2] for entry in second]
    assert first == second
    # AND those times are the vehicle's own: each message's time_boot_ms is no later than when it was read
    stamped = [(read_us, int(fields["time_boot_ms"])) for read_us, _, fields in first if "time_boot_ms" in fields]
    assert all(boot_ms * 1000 <= read_us for read_us, boot_ms in stamped)
    assert stamped[-1][1] > 5_000  # it flew: take-off, 3 m, landing


def test_a_message_sent_before_a_step_is_handled_at_the_step_s_first_instant():
    vehicle, port = _stepped_vehicle()
    gcs = Gcs(vehicle, port)
    try:
        vehicle.run_for(1.0)
        # GIVEN a parameter change sent while the vehicle holds at 1 s
        gcs.master.mav.param_set_send(1, 1, b"MPC_XY_VEL_MAX", 3.5, mavlink.MAV_PARAM_TYPE_REAL32)
        # WHEN the test asks for a step that checks its condition before any tick
        held_us = vehicle.time_us
        assert vehicle.run_until(lambda v: v.sitl.store.get("MPC_XY_VEL_MAX") == 3.5, 1.0)
        # THEN it was set at the held instant: no simulated time passed
        assert vehicle.time_us == held_us
        # AND the answer went out at that instant too
        echo = [m for m in gcs.read() if m.get_type() == "PARAM_VALUE"]
        assert [m.param_id for m in echo] == ["MPC_XY_VEL_MAX"] and echo[0].param_value == 3.5
    finally:
        gcs.close()
        vehicle.close()


def test_pausing_serves_the_link_and_holds_time_while_nothing_is_streamed():
    vehicle, port = _stepped_vehicle()
    gcs = Gcs(vehicle, port)
    try:
        vehicle.run_for(0.5)
        gcs.read()
        # WHEN the vehicle is asked for a parameter and paused, several times
        for _ in range(3):
            answer = gcs.ask(mavlink.MAVLink_param_request_read_message(1, 1, b"MPC_XY_VEL_MAX", -1), "PARAM_VALUE")
            # THEN it answers each, at the time it holds, and sends nothing else: no telemetry while held
            assert answer.param_id == "MPC_XY_VEL_MAX" and vehicle.time_us == 500_000
            assert vehicle.pause() == 500_000 and gcs.read() == []
        # AND the next step streams again, stamped with simulated time
        vehicle.run_for(0.1)
        stamps = [m.time_boot_ms for m in gcs.read() if hasattr(m, "time_boot_ms")]
        assert stamps and 500 <= min(stamps) and max(stamps) <= 600
    finally:
        gcs.close()
        vehicle.close()


def test_run_until_stops_at_the_first_check_at_which_its_condition_holds_and_at_its_timeout_otherwise():
    with SteppedVehicle(Sitl(SitlConfig(timing=STEPPED, seed=1))) as vehicle:
        # a step ends on the plant's step (1 ms) at or after the time asked
        assert vehicle.run_for(0.0101) == 11_000
        # a condition on time itself shows where the checks fall: every CHECK_PERIOD_US, on its multiples
        assert vehicle.run_until(lambda v: v.time_us >= 21_000, 1.0)
        assert vehicle.time_us == 24_000 and vehicle.time_us % CHECK_PERIOD_US == 0
        # a condition that never holds returns False at exactly the timeout
        assert not vehicle.run_until("armed", 0.5)
        assert vehicle.time_us == 524_000
        assert vehicle.run_until("landed", 0.5) and vehicle.time_us == 524_000  # holds already: no time passes


def test_a_stepped_vehicle_refuses_another_timing_and_bad_durations_and_conditions():
    with pytest.raises(ValueError, match="stepped"):
        SteppedVehicle(Sitl(SitlConfig(timing="lockstep")))
    with SteppedVehicle(Sitl(SitlConfig(timing=STEPPED))) as vehicle:
        for bad in (-1.0, math.nan, math.inf, "1"):
            with pytest.raises(ValueError, match="duration"):
                vehicle.run_for(bad)
        with pytest.raises(ValueError, match="unknown condition"):
            vehicle.run_until("armd", 1.0)
        with pytest.raises(ValueError, match="not a number"):
            vehicle.run_until("altitude>=high", 1.0)
        with pytest.raises(ValueError, match="whole number"):
            vehicle.run_until("item_reached=1.5", 1.0)
        assert vehicle.time_us == 0


def test_the_ground_station_s_own_clients_over_a_stepped_connection_count_simulated_time():
    from gcs_scripts import param_client
    from gcs_scripts.gcs_clock import now_s
    vehicle, port = _stepped_vehicle()
    try:
        # GIVEN the ground station's connect, over a connection whose waits step this vehicle
        master = mc.connect(f"udpout:127.0.0.1:{port}", timeout_s=5.0, stepper=vehicle)
        try:
            assert master.target_system == 1 and 0 < vehicle.time_us <= 20_000  # the first heartbeat's quantum
            # WHEN it reads a parameter THEN the paused vehicle answers: no simulated time passes
            held_us = vehicle.time_us
            assert param_client.get(master, "MPC_XY_VEL_MAX").value == pytest.approx(12.0)
            assert vehicle.time_us == held_us and now_s(master) == held_us / 1e6
            # AND a wait for what never comes lasts its timeout in simulated seconds, to the microsecond
            with pytest.raises(mc.GcsError, match="within 2 s"):
                mc.recv(master, "MISSION_ITEM_REACHED", 2.0)
            assert vehicle.time_us == held_us + 2_000_000
        finally:
            master.close()
    finally:
        vehicle.close()


def test_the_link_s_housekeeping_counts_simulated_time_a_silent_gcs_is_lost_after_com_dl_loss_t_of_it():
    vehicle, port = _stepped_vehicle()
    gcs = Gcs(vehicle, port)
    try:
        # GIVEN a ground station heard once, at 1 s, then silent (COM_DL_LOSS_T: 10 s)
        vehicle.run_for(1.0)
        gcs.master.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

        def lost() -> list[int]:
            gcs.read()
            return [t for t, kind, fields in gcs.log if kind == "STATUSTEXT" and "ground station lost" in fields["text"]]
        # WHEN the vehicle runs, far faster than the wall clock (seconds of it take a fraction of one)
        vehicle.run_for(10.0)
        # THEN it is not lost after exactly 10 simulated seconds of silence
        assert lost() == []
        while not lost() and vehicle.time_us < 12_000_000:
            vehicle.run_for(0.004)
        # AND lost as soon as it is more: the receive tick at 11.004 s sees it, the commander's next
        #     release (25 Hz: 11.040 s) tells it, that tick's transmit task sends it
        assert lost() == [11_044_000]
    finally:
        gcs.close()
        vehicle.close()
