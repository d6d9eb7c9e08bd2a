"""The test kit's parts in process: the command line it builds, the ports and URLs it hands out,
what its listener makes of MAVLink from the vehicle, and the readiness error's words."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim import sitl_cli
from firmware_sim.mavlink.profiles import PROFILES as VEHICLE_PROFILES
from slidequad_testing import LinkRequest, OptionsError, PortInUseError, VehicleOptions, plugin
from slidequad_testing.links import ClientLinks
from slidequad_testing.readiness import VehicleNotReady, wait_ready
from slidequad_testing.watch import StatusText, SystemSeen, VehicleWatch
from slidequad_testing.options import PROFILES


def test_the_kit_knows_the_vehicles_profiles():
    assert sorted(PROFILES) == sorted(VEHICLE_PROFILES)


def test_the_options_make_a_command_line_the_vehicle_parses_as_asked(tmp_path):
    options = VehicleOptions(profile="ardupilot", count=3, speedup=4, seed=7, params={"MIS_TAKEOFF_ALT": 3.5},
                             home=(-35.36, 149.16, 584.0), spacing_m=5.0, extra_args=("--link-loss", "0.1"))
    links = ClientLinks.resolve(LinkRequest(qgc_port=14550), probe_port=40000, count=3)
    args = sitl_cli.build_parser().parse_args(options.argv(tmp_path) + links.argv())
    assert (args.profile, args.count, args.speedup, args.seed, args.spacing) == ("ardupilot", 3, 4.0, 7, 5.0)
    assert args.param == [("MIS_TAKEOFF_ALT", 3.5)] and args.state_dir == tmp_path and args.link_loss == (0.1, 0.1)
    assert (args.home.lat_deg, args.home.lon_deg, args.home.alt_m) == (-35.36, 149.16, 584.0)
    assert args.no_default_links and args.status_interval == 0 and not args.lockstep
    assert args.gcs == [("127.0.0.1", 40000), ("127.0.0.1", links.pymavlink_port), ("127.0.0.1", 14550)]
    assert args.api == [("127.0.0.1", links.mavsdk_port)] and args.listen == [("127.0.0.1", links.listen_port)]
    ports = {40000, links.pymavlink_port, links.mavsdk_port, *range(links.listen_port, links.listen_port + 3)}
    assert len(ports) == 6  # every link its own port, the swarm's three listen ports too
    lockstep = sitl_cli.build_parser().parse_args(VehicleOptions(lockstep=True, logs=False).argv(tmp_path))
    assert lockstep.lockstep and lockstep.speedup is None and lockstep.no_log


@pytest.mark.parametrize("bad, words", [
    (dict(profile="inav"), "profile 'inav'"), (dict(count=0), "count 0"), (dict(speedup=-1.0), "speedup -1.0"),
    (dict(lockstep=True, speedup=2.0), "no speedup"), (dict(params={"X": float("nan")}), "parameter X"),
    (dict(home=(1.0, 2.0)), "home (1.0, 2.0)")])
def test_options_that_describe_no_vehicle_are_refused_by_name(bad, words):
    with pytest.raises(OptionsError, match=words.replace("(", r"\(").replace(")", r"\)")):
        VehicleOptions(**bad)


def test_clients_get_the_urls_pymavlink_and_mavsdk_take():
    links = ClientLinks(probe_port=1, pymavlink_port=14550, mavsdk_port=14540, listen_port=18000, qgc_port=None, count=2)
    assert links.pymavlink_url == "udpin:127.0.0.1:14550" and links.mavsdk_url == "udpin://127.0.0.1:14540"
    assert links.pymavlink_out_url(1) == "udpout:127.0.0.1:18001" and links.mavsdk_out_url(0) == "udpout://127.0.0.1:18000"
    none = ClientLinks(probe_port=1, pymavlink_port=None, mavsdk_port=None, listen_port=None, qgc_port=None)
    assert (none.pymavlink_url, none.mavsdk_url, none.pymavlink_out_url(0)) == (None, None, None)
    assert none.argv() == ["--no-default-links", "--gcs", "127.0.0.1:1"]


def test_a_listen_port_already_in_use_is_named_before_the_vehicle_starts():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        with pytest.raises(PortInUseError, match=f"UDP port 127.0.0.1:{port} \\(vehicle 1's listen port\\) is already in use"):
            ClientLinks.resolve(LinkRequest(listen_port=port), probe_port=1, count=1)
        with pytest.raises(PortInUseError, match=f"127.0.0.1:{port} \\(vehicle 2's listen port\\)"):
            ClientLinks.resolve(LinkRequest(listen_port=port - 1), probe_port=1, count=2)


def _send(port: int, *messages, system_id: int = 1) -> None:
    packer = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
        for msg in messages:
            out.sendto(msg.pack(packer), ("127.0.0.1", port))


def _until(condition, what: str):
    for _ in range(200):  # bounded: 10 s of 50 ms polls
        if condition():
            return
        time.sleep(0.05)
    raise AssertionError(what)


def test_the_watch_keeps_what_readiness_and_reports_need_per_vehicle():
    watch = VehicleWatch()
    watch.start()
    try:
        healthy = mavlink.MAV_SYS_STATUS_PREARM_CHECK | mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
        long_text = "x" * 50
        _send(watch.port,
              mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 3, 3),
              mavlink.MAVLink_system_time_message(0, 12_500),
              mavlink.MAVLink_sys_status_message(0, 0, healthy, 0, 0, -1, -1, 0, 0, 0, 0, 0, 0),
              mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_CRITICAL, b"Preflight Fail: no GPS", 0, 0),
              mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, long_text.encode(), 9, 0),
              mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, b"end", 9, 1))
        _send(watch.port, mavlink.MAVLink_sys_status_message(0, 0, 0, 0, 0, -1, -1, 0, 0, 0, 0, 0, 0), system_id=2)
        _until(lambda: len(watch.status_texts()) == 2 and watch.system(2).sys_status is not None, "the messages")
        one, two = watch.system(1), watch.system(2)
        assert one.heartbeat is not None and one.home is None and one.time_boot_ms == 12_500
        assert one.armable and not two.armable and two.heartbeat is None
        texts = watch.status_texts(1)
        assert [t.text for t in texts] == ["Preflight Fail: no GPS", long_text + "end"]  # chunks joined
        assert str(texts[0]) == "[sysid 1 t=12.5s] CRITICAL: Preflight Fail: no GPS"
        assert watch.status_texts(2) == []
    finally:
        watch.close()


def test_not_ready_names_what_never_came_with_the_vehicles_texts_and_output():
    text = StatusText(1, mavlink.MAV_SEVERITY_CRITICAL, "Preflight Fail: GPS fix too low", 4000)
    args = dict(seen_of=lambda sid: SystemSeen(heartbeat=object()), texts=lambda: [text],
                output_tail=lambda lines: "slidequad-sitl: vehicle on the ground\n", timeout_s=0.0)
    with pytest.raises(VehicleNotReady) as raised:
        wait_ready([1, 2], running=lambda: True, **args)
    message = str(raised.value)
    assert raised.value.missing == {1: ["home", "armable"], 2: ["home", "armable"]}
    assert "not within 0 s" in message and "no HOME_POSITION" in message and "MAV_SYS_STATUS_PREARM_CHECK" in message
    assert "CRITICAL: Preflight Fail: GPS fix too low" in message and "slidequad-sitl: vehicle on the ground" in message
    with pytest.raises(VehicleNotReady, match="the vehicle process exited"):
        wait_ready([1], running=lambda: False, **{**args, "timeout_s": 60.0})
    wait_ready([1], running=lambda: True, until="heartbeat", **args)  # heard is all it asks: returns


def test_the_documented_workflow_and_page_use_only_options_the_plugin_has():
    class Group:
        def __init__(self):
            self.names = set()

        def addoption(self, name, **_):
            self.names.add(name)

    group = Group()
    plugin.pytest_addoption(type("Parser", (), {"getgroup": lambda self, *a: group})())
    root = Path(__file__).resolve().parents[2]
    for doc in (root / "examples" / "ci" / "github-actions.yml", root / "docs" / "testing.md"):
        used = set(re.findall(r"--slidequad-[a-z-]+", doc.read_text()))
        assert used and used <= group.names, (doc, used - group.names)


def test_loading_the_plugin_loads_no_protocol_library_until_a_vehicle_is_asked_for():
    """pytest loads the plugin in every run of an environment where slidequad is installed."""
    probe = "import sys, slidequad_testing.plugin, slidequad_testing; slidequad_testing.VehicleOptions; " \
            "print(sorted(m for m in sys.modules if m.startswith(('pymavlink', 'firmware_sim', 'slidequad_fc'))))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert done.stdout.strip() == "[]", done.stdout + done.stderr
