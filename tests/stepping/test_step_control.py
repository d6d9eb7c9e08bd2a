"""The control channel as a client in another process sees it: JSON lines over loopback TCP, served
by a stepped vehicle (here in a thread of the test), with the ground station's client."""

from __future__ import annotations

import json
import re
import socket
import threading
import time

import pytest

from gcs_scripts.step_client import StepClient, StepError
from pymavlink import mavutil

from firmware_sim.runtime.pacing import STEPPED
from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig
from firmware_sim import sitl_cli
from firmware_sim.stepping.control import MAX_LINE_BYTES, ControlServer, serve_stepped
from firmware_sim.stepping.vehicle import SteppedVehicle

mavlink = mavutil.mavlink


@pytest.fixture
def served():
    """(control server, UDP port of the vehicle's MAVLink) with the server running in a thread."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    vehicle = SteppedVehicle(Sitl(SitlConfig(timing=STEPPED, seed=1, link=LinkConfig(
        default_links=False, listen=(("127.0.0.1", port),)))))
    server = ControlServer(vehicle)
    done = threading.Event()
    thread = threading.Thread(target=server.serve, args=(done.is_set,), daemon=True)
    thread.start()
    yield server, port
    done.set()
    thread.join(timeout=10)
    assert not thread.is_alive()
    server.close()
    vehicle.close()


def _lines(sock: socket.socket, requests: list[bytes]) -> list[dict]:
    """Send each request line, read one reply line for each."""
    reader = sock.makefile("rb")
    replies = []
    for request in requests:
        sock.sendall(request + b"\n")
        replies.append(json.loads(reader.readline()))
    return replies


def test_steps_conditions_and_state_through_the_client(served):
    server, _ = served
    with StepClient(server.address) as vehicle:
        assert vehicle.time() == 0
        assert vehicle.run_for(0.25) == 250_000 == vehicle.time_us
        assert vehicle.run_until("landed", 1.0) and vehicle.time_us == 250_000  # holds already
        assert not vehicle.run_until("armed", 0.5) and vehicle.time_us == 750_000
        assert vehicle.pause() == 750_000
        state = vehicle.state()
        assert (state["armed"], state["mode"], state["landed"], state["items_reached"]) == (False, "HOLD", True, [])


def test_bad_requests_get_a_clear_error_and_change_nothing(served):
    server, _ = served
    with socket.create_connection(server.address) as sock:
        replies = _lines(sock, [b'{"op": "run_for", "seconds": 0.1}', b"not json", b'["run_for"]', b'{"seconds": 1}',
                                b'{"op": "jump"}', b'{"op": "run_for"}', b'{"op": "run_for", "seconds": 1, "speed": 2}',
                                b'{"op": "run_for", "seconds": -1}', b'{"op": "run_for", "seconds": "1"}',
                                b'{"op": "run_for", "seconds": NaN}', b'{"op": "run_for", "seconds": 1e12}',
                                b'{"op": "run_until", "condition": "mode=FLYING", "timeout_s": 1}',
                                b'{"op": "run_until", "condition": 3, "timeout_s": 1, "id": "q7"}',
                                b'\xff\xfe', b"[" * 2000 + b"]" * 2000, b'{"op": "time", "id": 12}'])
        first, *bad, last = replies
        assert first == {"ok": True, "time_us": 100_000}
        errors = [reply["error"] for reply in bad]
        assert all(reply["ok"] is False and reply["time_us"] == 100_000 for reply in bad), replies
        assert "not a JSON line" in errors[0] and "JSON object" in errors[1]
        assert "unknown op None" in errors[2] and "unknown op 'jump'" in errors[3]
        assert "missing ['seconds']" in errors[4] and "unknown ['speed']" in errors[5]
        assert all("seconds: 0 to 86400 seconds" in e for e in errors[6:10])
        assert "no mode 'FLYING'" in errors[10] and "a condition is text" in errors[11]
        assert bad[11]["id"] == "q7" and "not a JSON line" in errors[12] and "nested too deep" in errors[13]
        # AND the channel still works, the vehicle where it was
        assert last == {"ok": True, "time_us": 100_000, "id": 12}


def test_a_line_too_long_is_answered_then_the_connection_closed_and_others_go_on(served):
    server, _ = served
    with socket.create_connection(server.address) as flooder, StepClient(server.address) as other:
        flooder.sendall(b"x" * (MAX_LINE_BYTES + 10))
        reader = flooder.makefile("rb")
        reply = json.loads(reader.readline())
        assert reply["ok"] is False and f"longer than {MAX_LINE_BYTES} bytes" in reply["error"]
        assert reader.readline() == b""  # closed
        assert other.run_for(0.1) == 100_000
    # AND a whole line over the limit, newline and all, is refused the same way, never run
    with socket.create_connection(server.address) as sender:
        sender.sendall(b'{"op": "run_for", "seconds": 1' + b" " * MAX_LINE_BYTES + b"}\n")
        reader = sender.makefile("rb")
        assert "longer than" in json.loads(reader.readline())["error"] and reader.readline() == b""
    with StepClient(server.address) as other:
        assert other.time() == 100_000


def test_the_link_is_served_while_paused_without_any_request_and_time_holds(served):
    server, port = served
    with StepClient(server.address) as vehicle:
        vehicle.run_for(0.5)
        gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        try:
            # WHEN a ground station asks the paused vehicle, with no step requested
            gcs.mav.param_request_read_send(1, 1, b"MPC_XY_VEL_MAX", -1)
            answer = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=30)
            # THEN it is answered, and simulated time has not moved
            assert answer is not None and answer.param_id == "MPC_XY_VEL_MAX"
            assert vehicle.time() == 500_000
        finally:
            gcs.close()


def test_a_refused_request_raises_step_error_with_the_vehicle_s_text_and_stop_ends_the_server(served):
    server, _ = served
    with StepClient(server.address) as vehicle:
        with pytest.raises(StepError, match="unknown condition 'armd'"):
            vehicle.run_until("armd", 1.0)
        vehicle.stop()
    assert server.stopped


def test_a_command_sent_before_a_step_request_is_handled_before_the_step_runs(served):
    server, port = served
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    try:
        with StepClient(server.address) as vehicle:
            vehicle.run_for(3.0)  # the estimate has converged: it may arm
            # GIVEN an arm command sent over MAVLink, from another socket, just before a step request
            gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            # WHEN the step asks for arming THEN it holds at once: the command was handled at the held time
            assert vehicle.run_until("armed", 1.0)
            assert vehicle.time_us == 3_000_000
            ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=30)
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    finally:
        gcs.close()


def test_slidequad_sitl_stepped_announces_its_channel_and_serves_without_mavlink_until_stopped():
    said = []
    thread = threading.Thread(target=serve_stepped, args=(Sitl(SitlConfig(timing=STEPPED)), 0, said.append),
                              daemon=True)
    thread.start()
    with _announced(said) as vehicle:
        assert vehicle.run_for(0.1) == 100_000
        vehicle.stop()
    thread.join(timeout=30)
    assert not thread.is_alive()


def _announced(said: list) -> StepClient:
    """A client of the channel whose announcement lands in `said` (the vehicle boots meanwhile)."""
    deadline = time.monotonic() + 60
    while not said:
        assert time.monotonic() < deadline, "no announcement"
        time.sleep(0.01)
    port = int(re.search(r"control channel tcp 127\.0\.0\.1:(\d+)", said[0]).group(1))
    return StepClient(("127.0.0.1", port))


@pytest.mark.parametrize("extra", [["--speedup", "2"], ["--duration", "5"], ["--count", "2"], ["--lockstep"]])
def test_slidequad_sitl_stepped_refuses_what_only_runs_on_its_own(extra, capsys):
    with pytest.raises(SystemExit) as exit_:
        sitl_cli.main(["--stepped", *extra, "--no-mavlink"])
    assert exit_.value.code == 2
    assert "--stepped" in capsys.readouterr().err
