"""`slidequad-sitl --count N`: several vehicles, one process each, under one supervisor process."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest
from conftest import E2E_SPEEDUP, free_port

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from firmware_sim import sitl_cli, swarm  # noqa: E402
from firmware_sim.sitl import DEFAULT_HOME  # noqa: E402
from slidequad_fc.geodesy import LocalProjection  # noqa: E402

mavlink = mavutil.mavlink


class SwarmProcess:
    """The supervisor as its own process, its output (children's included) collected line by line."""

    def __init__(self, args: list[str]):
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen([sys.executable, "-m", "firmware_sim.sitl_cli", "--status-interval", "0", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        self._lines: list[str] = []
        self._reader = threading.Thread(target=lambda: self._lines.extend(self.proc.stdout), daemon=True)
        self._reader.start()

    @property
    def output(self) -> str:
        return "".join(self._lines)

    def wait_for(self, pattern: str, timeout_s: float = 30.0) -> re.Match:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if match := re.search(pattern, self.output, re.MULTILINE):
                return match
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"no {pattern!r} in the output within {timeout_s} s:\n{self.output}")

    def stop(self, timeout_s: float = 20.0) -> int:
        """SIGTERM, as a process manager would; the supervisor's exit status."""
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f"the supervisor did not stop within {timeout_s} s:\n{self.output}") from None
        finally:
            self._reader.join(timeout=5.0)
            self.proc.stdout.close()


def receive(conn, seconds: float, until=None) -> list:
    """What arrives for `seconds` (or until `until(messages)` holds)."""
    messages, deadline = [], time.monotonic() + seconds
    while time.monotonic() < deadline and not (until and until(messages)):
        msg = conn.recv_match(blocking=True, timeout=0.1)
        if msg is not None and msg.get_type() != "BAD_DATA":
            messages.append(msg)
    return messages


def senders(messages, kind: str) -> list[int]:
    return [m.get_srcSystem() for m in messages if m.get_type() == kind]


def test_three_vehicles_on_one_gcs_port_each_answer_only_their_own_commands(tmp_path):
    # GIVEN one GCS listening on one UDP port and three vehicles told to send there, 10 m apart
    port = free_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    vehicles = SwarmProcess(["--count", "3", "--speedup", E2E_SPEEDUP, "--no-default-links",
                             "--gcs", f"127.0.0.1:{port}", "--spacing", "10", "--state-dir", str(tmp_path)])
    try:
        # THEN the GCS hears all three, system ids 1, 2, 3
        heard = receive(gcs, 30.0, lambda ms: set(senders(ms, "HEARTBEAT")) >= {1, 2, 3})
        assert set(senders(heard, "HEARTBEAT")) == {1, 2, 3}, vehicles.output
        pids = [int(p) for p in re.findall(r"^slidequad-sitl: vehicle sysid \d: pid (\d+)$", vehicles.output, re.M)]
        assert len(pids) == 3
        # WHEN it asks system 2 for its AUTOPILOT_VERSION (pymavlink's udpin writes to every vehicle)
        gcs.mav.command_long_send(2, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                  mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        replies = receive(gcs, 3.0)
        # THEN system 2 answers, exactly once, and the others ignore what is not addressed to them
        acks = [m for m in replies if m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE]
        assert [(m.get_srcSystem(), m.result) for m in acks] == [(2, mavlink.MAV_RESULT_ACCEPTED)]
        assert set(senders(replies, "AUTOPILOT_VERSION")) == {2}
        # AND they stand 0, 10 and 20 m east of home (GPS-grade estimates: within 1.5 m)
        positions = {m.get_srcSystem(): m for m in heard + replies if m.get_type() == "GLOBAL_POSITION_INT"}
        projection = LocalProjection(DEFAULT_HOME)
        for sysid in (1, 2, 3):
            p = positions[sysid]
            north, east, _ = projection.to_ned(p.lat * 1e-7, p.lon * 1e-7, p.alt * 1e-3)
            assert (north, east) == pytest.approx((0.0, 10.0 * (sysid - 1)), abs=1.5), sysid
    finally:
        gcs.close()
        status = vehicles.stop()
    # AND SIGTERM to the supervisor stops every vehicle cleanly: each printed its summary and is gone
    assert status == 0, vehicles.output
    for sysid in (1, 2, 3):
        assert f"[sysid {sysid}] simulated " in vehicles.output
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    # AND each vehicle kept its own state and logs
    for instance in (0, 1, 2):
        assert len(list((tmp_path / f"instance-{instance}" / "logs").glob("*/flight.tlog"))) == 1


def _port_pair() -> tuple[int, socket.socket]:
    """A free TCP port P, and a listening socket holding P+1."""
    for _ in range(50):
        port = free_port(socket.SOCK_STREAM)
        holder = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            holder.bind(("0.0.0.0", port + 1))
        except OSError:
            holder.close()
            continue
        holder.listen(1)
        return port, holder
    raise AssertionError("no free pair of adjacent TCP ports")


def test_a_vehicle_that_dies_is_reported_and_its_status_is_the_supervisors(tmp_path):
    # GIVEN two vehicles on TCP ports P and P+1, and P+1 taken
    port, holder = _port_pair()
    try:
        vehicles = SwarmProcess(["--count", "2", "--speedup", "1", "--no-default-links", "--tcp", str(port),
                                 "--state-dir", str(tmp_path)])
        try:
            # THEN the second says why it cannot start, the supervisor reports it, the first flies on
            vehicles.wait_for(rf"^\[sysid 2\] slidequad-sitl: .*tcp1: cannot bind TCP 0.0.0.0:{port + 1}: ")
            vehicles.wait_for(r"^slidequad-sitl: vehicle sysid 2 exited with status 2; 1 other still running$")
            vehicles.wait_for(rf"^\[sysid 1\]   tcp1: tcp server on 0.0.0.0:{port}$")
            assert vehicles.proc.poll() is None
        finally:
            status = vehicles.stop()
    finally:
        holder.close()
    # AND the supervisor's exit status is the worst of its vehicles'
    assert status == 2, vehicles.output
    assert "[sysid 1] simulated " in vehicles.output


def test_json_summary_is_one_list_of_every_vehicles_summary(tmp_path, capsys):
    handler = signal.getsignal(signal.SIGTERM)
    assert sitl_cli.main(["--count", "2", "--lockstep", "--duration", "1", "--no-mavlink", "--json-summary",
                          "--status-interval", "0", "--instance", "4", "--state-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert all(line.startswith(("[sysid 5] ", "[sysid 6] ", "slidequad-sitl: ")) for line in out[:-1])
    summaries = json.loads(out[-1])
    assert [(s["instance"], s["system_id"], s["exit_status"]) for s in summaries] == [(4, 5, 0), (5, 6, 0)]
    assert all(s["sim_time_s"] == pytest.approx(1.0, abs=0.002) for s in summaries)
    assert [s["log_dir"].split(os.sep)[-3] for s in summaries] == ["instance-4", "instance-5"]
    assert signal.getsignal(signal.SIGTERM) is handler  # the supervisor put its handlers back


# ------------------------------------------------------------------------------ the children's command lines
def parse(*argv: str):
    return sitl_cli.build_parser().parse_args(list(argv))


def test_each_vehicle_gets_its_own_instance_ports_seed_home_and_directories():
    args = parse("--count", "3", "--instance", "2", "--seed", "7", "--listen", "127.0.0.1:15000", "--tcp", "5760",
                 "--gcs", "10.0.0.5:14550", "--speedup", "2", "--duration", "9", "--stats-after", "3", "--param", "SQ_CTRL_MODE=1",
                 "--state-dir", "/s", "--log-dir", "/l", "--wipe", "--spacing", "5")
    child = sitl_cli.build_parser().parse_args(swarm.child_argv(args, 2))
    assert (child.instance, child.seed, child.count) == (4, 9, 1)
    assert (child.listen, child.tcp, child.gcs) == ([("127.0.0.1", 15002)], [5762], [("10.0.0.5", 14550)])
    assert (child.speedup, child.lockstep, child.duration, child.param) == (2.0, False, 9.0, [("SQ_CTRL_MODE", 1.0)])
    assert child.stats_after == 3.0
    assert (str(child.state_dir), str(child.log_dir), child.wipe) == ("/s/instance-4", "/l/instance-4", True)
    assert LocalProjection(args.home).to_ned(child.home.lat_deg, child.home.lon_deg, child.home.alt_m) == \
        pytest.approx((0.0, 10.0, 0.0), abs=1e-6)


def test_without_directories_each_vehicle_keeps_its_own_defaults():
    child = sitl_cli.build_parser().parse_args(swarm.child_argv(parse("--count", "2", "--lockstep", "--no-log"), 1))
    assert (child.state_dir, child.log_dir, child.no_log, child.lockstep, child.instance) == (None, None, True, True, 1)


def test_the_bad_radio_is_passed_on_to_every_vehicle_per_direction():
    args = parse("--count", "2", "--link-loss", "up=0.1,down=0.3", "--link-delay-ms", "200", "--link-reorder", "0.05")
    child = sitl_cli.build_parser().parse_args(swarm.child_argv(args, 1))
    assert (child.link_loss, child.link_delay_ms, child.link_reorder) == ((0.1, 0.3), (200.0, 200.0), (0.05, 0.05))
    assert (child.link_jitter_ms, child.link_dup) == ((0.0, 0.0), (0.0, 0.0))


def test_every_option_of_the_cli_is_passed_on_or_handled():
    dests = {a.dest for a in sitl_cli.build_parser()._actions if a.option_strings and a.dest != "help"}
    assert dests == swarm.PER_VEHICLE | swarm.PASSED_THROUGH | swarm.SUPERVISOR_ONLY | swarm.NEVER_WITH_COUNT


@pytest.mark.parametrize("argv, message", [
    (["--count", "3", "--instance", "253"], "system id would exceed 255"),
    (["--count", "3", "--tcp", "65534"], "past TCP port 65535"),
    (["--count", "2", "--spacing", "-1"], "--spacing"),
    (["--count", "0"], "--count must be 1 or more"),
])
def test_impossible_swarms_are_refused_before_any_vehicle_starts(argv, message, capsys):
    assert sitl_cli.main(argv) == 2
    captured = capsys.readouterr()
    assert message in captured.err and "sysid" not in captured.out
