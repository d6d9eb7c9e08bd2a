"""pymavlink through the emulator's own bad radio (--link-loss, --link-delay-ms): docs/bad_radio.md."""

from __future__ import annotations

import time

from conftest import E2E_SPEEDUP, free_port

from gcs_scripts import mission_client
from gcs_scripts.plan_files import PlanItem

mavlink = mission_client.mavlink
ATTEMPTS = 8


def _with_retries(what, *args):
    """`what(*args)`, again on a GcsError (a lost MISSION_COUNT or final ACK ends a try in silence)."""
    for attempt in range(ATTEMPTS):
        try:
            return what(*args)
        except mission_client.GcsError:
            if attempt == ATTEMPTS - 1:
                raise


def _mission(n: int) -> list[PlanItem]:
    return [PlanItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                     (0.0, 0.5, 0.0, float("nan")), 47.397742 + 1e-5 * k, 8.545594 + 2e-5 * k, 2.0 + 0.5 * k)
            for k in range(n)]


def test_a_20_item_mission_survives_20_percent_loss_both_ways(sitl_process):
    # GIVEN the emulator losing a fifth of the datagrams each way
    port = free_port()
    sitl = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}",
                         "--seed", "11", "--link-loss", "0.2"])
    master = mission_client.connect(f"udpout:127.0.0.1:{port}", timeout_s=30)
    try:
        # WHEN pymavlink uploads a 20-item mission and downloads it again (retrying what is lost)
        items = _mission(20)
        _with_retries(mission_client.upload_mission, master, items, 10.0)
        downloaded = _with_retries(mission_client.download_mission, master, 10.0)
    finally:
        master.close()
    output = sitl.stop()
    # THEN it came back intact, item for item
    sent = [mission_client.item_message(master, seq, item) for seq, item in enumerate(items)]
    fields = ("seq", "command", "frame", "x", "y", "z", "param1", "param2", "param3", "autocontinue")
    assert [tuple(getattr(m, f) for f in fields) for m in downloaded] == \
           [tuple(getattr(m, f) for f in fields) for m in sent], output
    # AND the banner and the summary said what the radio did
    assert "bad radio on the UDP endpoints (seed 11): up loss 0.2" in output
    assert "link listen1 up:" in output and "link listen1 down:" in output
    dropped = [line for line in output.splitlines() if line.startswith("link listen1")]
    assert all(int(line.split(", ")[1].split()[0]) > 0 for line in dropped), dropped


def test_a_ping_round_trip_takes_at_least_twice_the_delay(sitl_process):
    # GIVEN the emulator delaying every datagram by 200 ms of wall time each way
    port = free_port()
    sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}",
                  "--link-delay-ms", "200"])
    master = mission_client.connect(f"udpout:127.0.0.1:{port}", timeout_s=30)
    try:
        rtts = []
        for seq in range(3):
            # WHEN a PING request goes out
            sent = time.monotonic()
            master.mav.ping_send(int(sent * 1e6), seq, 0, 0)
            # THEN its answer comes back no sooner than 2 x 200 ms (a lower bound only: not a performance test)
            mission_client.recv(master, "PING", 10.0,
                                lambda m, seq=seq: m.seq == seq and m.target_system == master.source_system)
            rtts.append(time.monotonic() - sent)
    finally:
        master.close()
    assert min(rtts) >= 0.4, rtts
