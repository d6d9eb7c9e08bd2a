"""MAVProxy's `rc` and `switch` flying `slidequad-sitl --profile ardupilot` in LOITER: RC_CHANNELS_OVERRIDE
as ArduCopter reads it (from SYSID_MYGCS 255, MAVProxy's own id). The vehicle's position is read by a
second, pymavlink client on the same port (LOCAL_POSITION_NED)."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink import mavutil

from conftest import E2E_SPEEDUP, free_port
from mavproxy_driver import MavproxyDriver

WAIT_S = 60.0


class Watcher:
    """A pymavlink peer of the vehicle's listen port that keeps its latest position and mode."""

    def __init__(self, port: int):
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=250, source_component=190)
        self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        self.position = None
        self.custom_mode = None

    def pump(self) -> None:
        while (msg := self.conn.recv_match(blocking=False)) is not None:
            if msg.get_type() == "LOCAL_POSITION_NED":
                self.position = (msg.x, msg.y, msg.z)
            elif msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == 1:
                self.custom_mode = msg.custom_mode

    def until(self, done, what: str):
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline:
            self.pump()
            if self.position is not None and done(self):
                return self.position
            time.sleep(0.05)
        raise AssertionError(f"{what}: not within {WAIT_S:g} s; position {self.position}, mode {self.custom_mode}")

    def settle(self, seconds: float):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.pump()
            time.sleep(0.05)
        return self.position


@pytest.mark.timeout(240)
def test_mavproxy_rc_flies_loiter_forward_holds_when_centred_and_switch_changes_mode(sitl_process, tmp_path):
    port = free_port()
    sitl = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}",
                         "--profile", "ardupilot", "--wipe", "--param", "FLTMODE6=9"])  # switch 6: LAND
    mp = MavproxyDriver(f"udpout:127.0.0.1:{port}", tmp_path, ["--streamrate=5"])
    watcher = Watcher(port)
    try:
        mp.expect(r"Received \d+ parameters", WAIT_S, since=0)
        watcher.until(lambda w: True, "a position")
        mp.command("mode guided", r"GUIDED", 20.0)
        time.sleep(2.0)
        mp.send("arm throttle")
        mp.send("takeoff 5")
        watcher.until(lambda w: w.position[2] < -4.8, "took off to 5 m")
        for channel in (1, 3, 4):  # sticks centred before the pilot mode
            mp.send(f"rc {channel} 1500")
        mp.send("rc 2 1500")
        mp.command("mode loiter", r"LOITER", 20.0)
        held = watcher.settle(3.0 / float(E2E_SPEEDUP) + 1.0)
        again = watcher.settle(2.0)
        assert math.dist(held, again) < 0.3  # centred sticks: Loiter holds (measured 0.05 m)
        mp.send("rc 2 1300")  # pitch stick forward
        moved = watcher.settle(2.0)
        assert moved[0] - again[0] > 2.0  # forward is north at yaw 0
        mp.send("rc 2 1500")
        watcher.settle(4.0)
        stop = watcher.settle(0.5)
        assert math.dist(stop, watcher.settle(2.0)) < 0.3  # released: holds where it stopped
        mp.send("switch 6")  # MAVProxy's mode switch: channel 5 to position 6, FLTMODE6 = LAND
        watcher.until(lambda w: w.custom_mode == 9, "LAND from the mode switch")
    except AssertionError as exc:
        mp.close()
        raise AssertionError(f"{exc}\n--- MAVProxy ---\n{mp.tail()}\n--- slidequad-sitl ---\n{sitl.stop()}") from None
    finally:
        mp.close()
        watcher.conn.close()
    sitl.stop()
