"""A GCS on another machine: the vehicle in one network namespace, pymavlink GCSs in another.

Two "hosts" joined by a veth pair (see netns.py). Host A runs `slidequad-sitl`, host B the
gcs_scripts mission flight; the only way between them is the veth and B's address is not
loopback, so this is the `--gcs HOST:PORT` / `--listen` set-up of docs/remote_gcs.md for real.
Skipped (with the reason) where network namespaces cannot be made: not Linux, no iproute2, not root.
Each namespace has its own ports, so the well-known ones (14550, 14560, 5760) are used as is.
"""

from __future__ import annotations

import json
import sys

from tests.net import netns
import pytest

pytestmark = pytest.mark.timeout(300)

SPEEDUP = "4"  # as tests/e2e: paced lockstep, slower (not different) where the machine cannot keep up
WAYPOINTS = 4


@pytest.fixture(scope="module", autouse=True)
def no_leftover_namespaces():
    """After the module: none of this run's namespaces may remain (removed here if any do)."""
    yield
    left = netns.leftovers()
    for name in left:
        netns._ip("netns", "del", name, check=False)
    assert not left, f"network namespaces left behind: {left}"


@pytest.fixture
def hosts():
    """Hosts A and B on a fresh /30; everything started in them is stopped and they are deleted after
    the test, passed or not. The processes' output is printed then (pytest shows it on failure)."""
    reason = netns.unavailable_reason()
    if reason:
        pytest.skip(reason)
    two = netns.TwoHosts.create()
    try:
        yield two
    finally:
        try:
            two.close()
        finally:
            print(f"A = {two.a}\nB = {two.b}\n{two.outputs()}")


def start_vehicle(hosts: netns.TwoHosts, state_dir, link_args: list[str]) -> netns.NetnsProcess:
    vehicle = hosts.start(hosts.a, [sys.executable, "-m", "firmware_sim.sitl_cli", "--no-default-links", *link_args,
                                    "--speedup", SPEEDUP, "--state-dir", str(state_dir), "--status-interval", "0"],
                          label="slidequad-sitl")
    vehicle.wait_for_output("state in", timeout_s=30.0)  # the banner: endpoints are bound by then
    return vehicle


def fly_from_b(hosts: netns.TwoHosts, url: str) -> dict:
    """gcs_scripts.fly_mission in host B on `url`; its JSON report (it must exit 0)."""
    gcs = hosts.run(hosts.b, [sys.executable, "-m", "gcs_scripts.fly_mission", "--connect", url, "--json",
                              "--timeout", "120"], timeout_s=180.0, label="fly_mission")
    assert gcs.proc.returncode == 0, f"fly_mission failed\n{hosts.outputs()}"
    return json.loads(gcs.stdout.strip().splitlines()[-1])


def assert_flown(report: dict) -> None:
    """The download matched, every item was reached in order, close, and it landed disarmed."""
    assert report["download_matches"], report
    assert sorted(report["reached_s"], key=int) == [str(seq) for seq in range(WAYPOINTS)], report
    times = [report["reached_s"][str(seq)] for seq in range(WAYPOINTS)]
    assert times == sorted(times), report
    assert all(d < 0.35 for d in report["closest_approach_m"].values()), report
    assert report["landed"] and report["disarmed"], report


def assert_crossed_veth(hosts: netns.TwoHosts, before: dict[str, int]) -> None:
    """The flight's traffic went through A's veth end, both ways: telemetry out (hundreds of packets
    a flight), and in at least the mission upload and download (COUNT and the items, REQUEST_LIST, the
    item requests and the ACK: 2 N + 3 messages; one datagram each)."""
    after = hosts.veth_packets(hosts.a)
    sent, received = after["tx"] - before["tx"], after["rx"] - before["rx"]
    assert sent > 200 and received >= 2 * WAYPOINTS + 3, \
        f"veth of A: {sent} packets out, {received} in during the flight"


def assert_clean_exit(vehicle: netns.NetnsProcess) -> None:
    assert vehicle.stop() == 0, vehicle.describe()
    assert "real-time factor" in vehicle.stdout, vehicle.describe()


@pytest.mark.slow
def test_vehicle_sends_first_to_a_gcs_on_another_host(hosts, tmp_path):
    # GIVEN the vehicle in host A sending first to host B's address (`--gcs B:14550`, like PX4 to QGC)
    vehicle = start_vehicle(hosts, tmp_path / "state", ["--gcs", f"{hosts.b.ip}:14550"])
    # THEN a listener in B (udpin, silent) hears its heartbeat, from A's address: it came over the veth
    heard = hosts.probe_heartbeat(hosts.b, "udpin:0.0.0.0:14550", timeout_s=10.0)
    assert heard["heartbeat"], f"{heard}\n{hosts.outputs()}"
    assert heard["sysid"] == 1 and heard["address"][0] == hosts.a.ip, heard
    # WHEN the mission script in B waits on udpin:0.0.0.0:14550, uploads, downloads, flies and lands
    before = hosts.veth_packets(hosts.a)
    report = fly_from_b(hosts, "udpin:0.0.0.0:14550")
    # THEN the mission came back identical, was flown in order, and the vehicle landed disarmed
    assert_flown(report)
    assert_crossed_veth(hosts, before)
    assert_clean_exit(vehicle)


@pytest.mark.slow
def test_gcs_on_another_host_connects_to_the_vehicle(hosts, tmp_path):
    # GIVEN the vehicle in host A waiting for GCSs on UDP 14560 (`--listen`) and TCP 5760 (`--tcp`)
    vehicle = start_vehicle(hosts, tmp_path / "state", ["--listen", "0.0.0.0:14560", "--tcp", "5760"])
    # THEN host A reaches it on its own loopback, host B does not (separate hosts, nothing shared) ...
    assert hosts.probe_heartbeat(hosts.a, "udpout:127.0.0.1:14560", timeout_s=5.0)["heartbeat"], hosts.outputs()
    assert not hosts.probe_heartbeat(hosts.b, "udpout:127.0.0.1:14560", timeout_s=2.0)["heartbeat"]
    # ... but B reaches it at A's address, over UDP and over TCP
    for url in (f"udpout:{hosts.a.ip}:14560", f"tcp:{hosts.a.ip}:5760"):
        heard = hosts.probe_heartbeat(hosts.b, url, timeout_s=10.0)
        assert heard["heartbeat"] and heard["sysid"] == 1, f"{url}: {heard}\n{hosts.outputs()}"
        assert heard["address"] == [hosts.a.ip, int(url.rsplit(":", 1)[1])], heard
    # WHEN the mission script in B connects first (udpout:A:14560, like QGC or MAVProxy to a remote vehicle)
    before = hosts.veth_packets(hosts.a)
    report = fly_from_b(hosts, f"udpout:{hosts.a.ip}:14560")
    # THEN the same mission, flown and landed, all of it through the veth
    assert_flown(report)
    assert_crossed_veth(hosts, before)
    assert_clean_exit(vehicle)
