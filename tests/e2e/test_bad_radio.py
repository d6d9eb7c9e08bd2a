"""Real clients through the emulator's own bad radio (--link-loss, --link-delay-ms, --link-reorder):
pymavlink (our mission_client) and MAVSDK upload and download a mission and get it back field by
field. Sizes and retry counts come from bench/bench_lossy_transfer.py (docs/bad_radio.md, "What each
client survives"): each client gets a mission well inside its limit, and is retried a bounded
number of times at the application level, as a user presses "upload" again."""

from __future__ import annotations

import asyncio
import time

import pytest
from conftest import E2E_SPEEDUP, free_port

from gcs_scripts import mission_client
from gcs_scripts.plan_files import PlanItem

mavlink = mission_client.mavlink
ATTEMPTS = 8
MAVSDK_BOUND_S = 120.0  # outer bound of one MAVSDK call (its own retries end a failed one within seconds)
# A radio 50 ms away with 20 ms of jitter that holds back one datagram in ten behind the next: in
# order mostly, round trips of 100 to 240 ms, reordered now and then by the jitter and the hold-back.
DELAY_AND_REORDER = ["--link-delay-ms", "50", "--link-jitter-ms", "20", "--link-reorder", "0.1"]
FIELDS = ("seq", "command", "frame", "x", "y", "z", "param1", "param2", "param3", "autocontinue")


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


def _listening_vehicle(sitl_process, radio: list[str], seed: int = 11) -> tuple[int, object]:
    port = free_port()
    sitl = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}",
                         "--seed", str(seed), *radio])
    return port, sitl


def _pymavlink_round_trip(port: int, size: int) -> tuple[list, list]:
    """Upload `size` items with mission_client and download them (each retried); (sent, downloaded)
    as MISSION_ITEM_INT field tuples."""
    master = mission_client.connect(f"udpout:127.0.0.1:{port}", timeout_s=30)
    try:
        items = _mission(size)
        _with_retries(mission_client.upload_mission, master, items, 10.0)
        downloaded = _with_retries(mission_client.download_mission, master, 10.0)
    finally:
        master.close()
    sent = [mission_client.item_message(master, seq, item) for seq, item in enumerate(items)]
    return ([tuple(getattr(m, f) for f in FIELDS) for m in sent],
            [tuple(getattr(m, f) for f in FIELDS) for m in downloaded])


def test_a_20_item_mission_survives_20_percent_loss_both_ways(sitl_process):
    # GIVEN the emulator losing a fifth of the datagrams each way
    port, sitl = _listening_vehicle(sitl_process, ["--link-loss", "0.2"])
    # WHEN pymavlink uploads a 20-item mission and downloads it again (retrying what is lost)
    sent, downloaded = _pymavlink_round_trip(port, 20)
    output = sitl.stop()
    # THEN it came back intact, item for item
    assert downloaded == sent, output
    # AND the banner and the summary said what the radio did
    assert "bad radio on the UDP endpoints (seed 11): up loss 0.2" in output
    assert "link listen1 up:" in output and "link listen1 down:" in output
    dropped = _impairment_lines(output)
    assert all(int(line.split(", ")[1].split()[0]) > 0 for line in dropped), dropped


def _impairment_lines(output: str) -> list[str]:
    """The exit summary's bad-radio lines ("link listen1 up: ..." and "... down: ...")."""
    return [line for line in output.splitlines() if line.startswith(("link listen1 up:", "link listen1 down:"))]


def _reordered(output: str) -> int:
    """Datagrams the radio reordered, both directions, from the exit summary."""
    return sum(int(line.split(", ")[3].split()[0]) for line in _impairment_lines(output))


def test_pymavlink_round_trips_a_50_item_mission_through_delay_and_reordering(sitl_process):
    # GIVEN the emulator 50 ms (+0..20 ms) away each way, holding back one datagram in ten
    port, sitl = _listening_vehicle(sitl_process, DELAY_AND_REORDER)
    # WHEN pymavlink uploads 50 items and downloads them
    sent, downloaded = _pymavlink_round_trip(port, 50)
    output = sitl.stop()
    # THEN they came back intact, and the radio did reorder datagrams on the way
    assert downloaded == sent, output
    assert _reordered(output) > 0, output


# --------------------------------------------------------------------------------------- MAVSDK
@pytest.fixture
def mavsdk_transfer():
    pytest.importorskip("mavsdk.asyncio", reason="needs the MAVSDK client library: pip install 'mavsdk>=4'")
    import mavsdk_transfer
    return mavsdk_transfer


async def _bounded_attempts(call, attempts: int, failed: type) -> tuple[int, object]:
    """(attempts used, result) of `call()` tried up to `attempts` times; the last failure is raised."""
    for attempt in range(1, attempts + 1):
        try:
            return attempt, await call()
        except failed:
            if attempt == attempts:
                raise


def _mavsdk_round_trip(mt, port: int, size: int, attempts: int) -> tuple[list, list, tuple[int, int]]:
    """MAVSDK uploads `size` items (mission_raw) and downloads them, each tried up to `attempts`
    times; (sent, downloaded) as field tuples and the attempts each took."""
    items = mt.waypoints(size)

    async def round_trip():
        async with mt.connected(f"udpout://127.0.0.1:{port}") as missions:
            try:
                ups, _ = await _bounded_attempts(lambda: missions.upload(items, MAVSDK_BOUND_S), attempts,
                                                 mt.TransferFailed)
                downs, (_, got) = await _bounded_attempts(lambda: missions.download(MAVSDK_BOUND_S), attempts,
                                                          mt.TransferFailed)
            except mt.TransferFailed as error:
                raise AssertionError(f"{error}\n--- MAVSDK log (tail):\n" + "\n".join(list(missions.log)[-30:]))
            return got, (ups, downs)

    got, tries = asyncio.run(round_trip())
    return [mt.fields(i) for i in items], [mt.fields(i) for i in got], tries


@pytest.mark.timeout(400)
def test_mavsdk_round_trips_a_20_item_mission_through_20_percent_loss_both_ways(sitl_process, mavsdk_transfer):
    # GIVEN the emulator losing a fifth of the datagrams each way
    port, sitl = _listening_vehicle(sitl_process, ["--link-loss", "0.2"], seed=12)
    # WHEN MAVSDK uploads 20 items and downloads them, each tried up to 8 times (one upload in four
    # fails on its own through this radio: a lost final MISSION_ACK is never asked for again)
    sent, downloaded, tries = _mavsdk_round_trip(mavsdk_transfer, port, 20, ATTEMPTS)
    output = sitl.stop()
    print(f"\nMAVSDK through 20 % loss: upload and download took {tries} attempts")
    # THEN the mission came back field by field as it went
    assert downloaded == sent, output


@pytest.mark.timeout(400)
def test_mavsdk_round_trips_a_50_item_mission_through_delay_and_reordering(sitl_process, mavsdk_transfer):
    # GIVEN the emulator 50 ms (+0..20 ms) away each way, holding back one datagram in ten
    port, sitl = _listening_vehicle(sitl_process, DELAY_AND_REORDER)
    # WHEN MAVSDK uploads 50 items and downloads them (tried up to 3 times each)
    sent, downloaded, tries = _mavsdk_round_trip(mavsdk_transfer, port, 50, 3)
    output = sitl.stop()
    print(f"\nMAVSDK through delay and reordering: upload and download took {tries} attempts")
    # THEN the mission came back field by field, and the radio did reorder datagrams on the way
    assert downloaded == sent, output
    assert _reordered(output) > 0, output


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
