"""MAVSDK (the real C++ client, through mavsdk >= 4's asyncio API) against `slidequad-sitl` in its own process.

The paper's four waypoints as a MAVSDK mission: upload, download (plan and raw items) compared
with what was sent, arm, take off (`action.takeoff()`: to the vehicle's MIS_TAKEOFF_ALT), start,
follow the progress to the end, land, disarmed. Both UDP layouts: the vehicle waiting for the GCS
(`--listen`, MAVSDK `udpout://`) and the vehicle sending first to a MAVSDK that listens (`--gcs`,
MAVSDK `udpin://`, as PX4 SITL does towards port 14540).
"""

from __future__ import annotations

import asyncio
import math
import time

import pytest

pytest.importorskip("mavsdk.asyncio", reason="needs the MAVSDK client library: pip install 'mavsdk>=4'")

from conftest import E2E_SPEEDUP, free_port  # noqa: E402
from mavsdk_flight import PAPER_WAYPOINTS_NEU_M, fly  # noqa: E402

ACCEPTANCE_M = 0.3           # horizontal, the plan's (MISSION_ITEM_INT param2)
ALTITUDE_ACCEPTANCE_M = 0.5  # vertical: the vehicle's NAV_MC_ALT_RAD default (PX4's too)
SPEED_M_S = 1.5
MIS_TAKEOFF_ALT_M = 2.5      # the vehicle's default, PX4's too


@pytest.mark.timeout(240)
@pytest.mark.parametrize("layout", ["udpout", "udpin"])
def test_mavsdk_flies_the_paper_waypoints_and_lands(sitl_process, layout):
    # GIVEN the emulator at 4x real time on a free loopback port, and MAVSDK on the other end
    port = free_port()
    if layout == "udpout":
        sitl = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}"])
    else:
        sitl = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--gcs", f"127.0.0.1:{port}"])
    url = f"{layout}://127.0.0.1:{port}"
    # WHEN MAVSDK waits for a healthy vehicle, uploads the waypoints, checks the download, flies and lands
    started = time.monotonic()
    try:
        report = asyncio.run(fly(url, points_neu_m=PAPER_WAYPOINTS_NEU_M, speed_m_s=SPEED_M_S,
                                 acceptance_m=ACCEPTANCE_M))
    except AssertionError as error:
        raise AssertionError(f"{error}\n--- slidequad-sitl output:\n{sitl.stop()}") from None
    wall_s = time.monotonic() - started
    output = sitl.stop()
    closest = {seq: tuple(round(v, 3) for v in d) for seq, d in report.closest_approach_m.items()}
    print(f"\nMAVSDK {layout}: {wall_s:.1f} s wall, steps {report.durations_s}, arm {report.arm_attempts}, "
          f"takeoff to {report.hover_relative_m:.2f} m, progress {report.progress}, "
          f"closest (3-D, horizontal, vertical) {closest}")
    # THEN the vehicle was healthy with a home before arming, and the mission came back as uploaded
    assert all(report.health.values()), report.health
    assert report.uploaded_items == len(PAPER_WAYPOINTS_NEU_M)
    assert report.wire_items == 2 * len(PAPER_WAYPOINTS_NEU_M)  # a speed item after every waypoint
    assert not report.plan_mismatches and not report.wire_mismatches
    # and MAVSDK's takeoff (NAV_TAKEOFF, all NaN) climbed to MIS_TAKEOFF_ALT (PX4's default 2.5 m) and held
    assert report.takeoff_altitude_m == pytest.approx(MIS_TAKEOFF_ALT_M)
    assert abs(report.hover_relative_m - MIS_TAKEOFF_ALT_M) < ALTITUDE_ACCEPTANCE_M, report.hover_relative_m
    in_order = iter(report.flight_modes)
    assert all(mode in in_order for mode in ("TAKEOFF", "HOLD", "MISSION")), report.flight_modes
    # and it flew the mission in MISSION mode, item after item, through every waypoint, to the end
    assert "MISSION" in report.flight_modes, report.flight_modes
    currents = [current for current, _ in report.progress]
    assert currents == sorted(currents) and currents[-1] == len(PAPER_WAYPOINTS_NEU_M), report.progress
    assert all(total == len(PAPER_WAYPOINTS_NEU_M) for _, total in report.progress), report.progress
    assert report.mission_finished
    assert all(horizontal < ACCEPTANCE_M + 0.05 and vertical < ALTITUDE_ACCEPTANCE_M
               for _, horizontal, vertical in report.closest_approach_m.values()), closest
    assert all(math.isfinite(v) for v in report.home)
    # and it landed and disarmed
    assert report.landed and report.disarmed
    assert report.landed_states[-1] == "ON_GROUND" and "IN_AIR" in report.landed_states, report.landed_states
    # and the emulator shut down cleanly with its summary
    assert "real-time factor" in output
