"""MAVProxy (the real ground station, headless) against `slidequad-sitl`: the paper's mission, typed.

MAVProxy is driven as a user would: one command at a time on its stdin, each answered (see
`mavproxy_driver`). A QGC WPL 110 file (item 0 = home, as the format has it) is loaded with
`wp load`, read back with `wp list`, the vehicle armed with `arm throttle`, put into its mission
mode, the mission flown to its last item, landed, and the vehicle disarms itself on the ground.
And `wp changealt`, which MAVProxy sends as MISSION_WRITE_PARTIAL_LIST, against the ardupilot
profile: only the items it names change.

- ardupilot profile: ArduCopter mode numbers, so `mode auto` / `mode land` work as on ArduCopter,
  and item 0 is home (never flown): the flown items are 1..4.
- px4 profile: MAVProxy's `mode` for AUTO.MISSION is unreliable (with a PX4 autopilot its mode
  table holds (base, main, sub) tuples, which `mode` passes on as DO_SET_MODE param1), so `long DO_SET_MODE 1 4 4` (main AUTO, sub MISSION) and `long NAV_LAND`. MAVProxy
  uploads the file as it is and PX4 has no home item: item 0 (home, on the ground) is a waypoint
  like the others, so the flown items are 0..4.

UDP is lossy when a process falls behind: MAVProxy, pure Python, reads every datagram through all
its modules, and on a loaded machine its socket overflows. So it is asked for 1 Hz streams
(`--streamrate 1`; its default 4 Hz for every stream is about 380 datagrams per wall second at 4x
speed-up), and a one-shot answer that may be lost (a COMMAND_ACK, a MISSION_ITEM_REACHED) is
backed by what MAVProxy shows of the state (armed, mode, MISSION_CURRENT).
"""

from __future__ import annotations

import importlib.util
import math
import re
import time

import pytest

from conftest import E2E_SPEEDUP, free_port

if importlib.util.find_spec("MAVProxy") is None or importlib.util.find_spec("MAVProxy.mavproxy") is None:
    pytest.skip("MAVProxy is not installed (pip install --no-deps MAVProxy pymavlink pyserial numpy)",
                allow_module_level=True)

from pymavlink import mavextra, mavutil  # noqa: E402

from gcs_scripts.fly_mission import PAPER_WAYPOINTS_NEU_M  # noqa: E402
from mavproxy_driver import MavproxyDriver, MavproxyError  # noqa: E402

mavlink = mavutil.mavlink

HOME = (47.397742, 8.545594, 488.0)  # slidequad-sitl's default home (lat, lon, alt AMSL)
ACCEPTANCE_M = 0.3
CASE_BUDGET_S = 90.0  # wall seconds per profile (a good run takes 10-45 s); both stay under 240 s

# `wp list` prints one line per item (MAVProxy lib/mission_item_protocol.py, show_and_save)
WP_LINE = re.compile(r"(\d+) (\d+) (-?\d+\.\d+) (-?\d+\.\d+) (-?\d+\.\d+) p1=(\S+) p2=(\S+) p3=(\S+) p4=(\S+) "
                     r"cur=(\d) auto=(\d)")
REACHED = re.compile(r"< MISSION_ITEM_REACHED \{seq : (\d+)")  # `watch MISSION_ITEM_REACHED`
CURRENT = re.compile(r"(?:^|> )waypoint (\d+)$")  # the wp module on each change of MISSION_CURRENT.seq
ACK = "Got COMMAND_ACK: {}: (\\w+)"  # mavproxy_link.py: "Got COMMAND_ACK: %s: %s" % (cmd[8:], result[11:])
ARMED = r"(?<!DIS)ARMED\b"  # mavproxy_link.py says ARMED / DISARMED on each HEARTBEAT change

PROFILES = {
    # profile: (mission mode command, its ACK's command name, mode shown, land command, its ACK, first flown seq)
    "ardupilot": ("mode auto", "DO_SET_MODE", "AUTO", "mode land", "DO_SET_MODE", 1),
    "px4": ("long DO_SET_MODE 1 4 4", "DO_SET_MODE", "MISSION", "long NAV_LAND 0 0 0 nan nan nan nan",
            "NAV_LAND", 0),
}


def wpl_110(path, home, points_neu_m, acceptance_m: float) -> list[tuple]:
    """Write a QGC WPL 110 file: home as item 0 (frame 0, AMSL), then NAV_WAYPOINTs in frame 3
    (GLOBAL_RELATIVE_ALT) at (north, east, up) metres from home. Returns the rows written."""
    lat0, lon0, alt0 = home
    rows = [(0, 1, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 0.0, 0.0, lat0, lon0, alt0, 1)]
    for seq, (north, east, up) in enumerate(points_neu_m, start=1):
        lat, lon = mavextra.gps_offset(lat0, lon0, east, north)
        rows.append((seq, 0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_CMD_NAV_WAYPOINT,
                     0.0, acceptance_m, 0.0, 0.0, lat, lon, up, 1))
    with open(path, "w") as f:
        f.write("QGC WPL 110\n")
        for r in rows:
            f.write("\t".join([str(r[0]), str(r[1]), str(r[2]), str(r[3]), *(f"{v:.8f}" for v in r[4:8]),
                               f"{r[8]:.10f}", f"{r[9]:.10f}", f"{r[10]:.6f}", str(r[11])]) + "\n")
    return rows


def listed_mismatches(rows: list[tuple], listed: list[re.Match]) -> list[str]:
    """What `wp list` showed that differs from the file (lat/lon to 2e-7 deg: MAVProxy truncates to degE7)."""
    problems = []
    for row, m in zip(rows, listed):
        seq = row[0]
        command, frame = int(m.group(1)), int(m.group(2))
        lat, lon, alt = float(m.group(3)), float(m.group(4)), float(m.group(5))
        params = [float(m.group(i)) for i in range(6, 10)]
        autocontinue = int(m.group(11))
        if (command, frame, autocontinue) != (row[3], row[2], row[11]):
            problems.append(f"item {seq}: command/frame/autocontinue {(command, frame, autocontinue)} "
                            f"!= {(row[3], row[2], row[11])}")
        if abs(lat - row[8]) > 2e-7 or abs(lon - row[9]) > 2e-7 or abs(alt - row[10]) > 1e-4:
            problems.append(f"item {seq}: position {(lat, lon, alt)} != {row[8:11]}")
        for i, (got, want) in enumerate(zip(params, row[4:8]), start=1):
            if not (abs(got - want) <= 0.051 or (math.isnan(got) and math.isnan(want))):  # printed as %.1f
                problems.append(f"item {seq}: p{i} {got} != {want}")
    return problems


class Budget:
    """One wall-clock deadline for a whole case; each wait gets min(its own limit, what is left)."""

    def __init__(self, seconds: float):
        self.deadline = time.monotonic() + seconds

    def __call__(self, limit_s: float) -> float:
        left = self.deadline - time.monotonic()
        if left <= 0:
            raise MavproxyError("the case's wall-clock budget is spent")
        return min(limit_s, left)


def status_field(mp: MavproxyDriver, message: str, fields: tuple[str, ...], timeout_s: float) -> tuple[int, ...]:
    """`status MESSAGE`: the named integer fields of the latest one MAVProxy holds."""
    line = mp.command(f"status {message}", rf"{message} \{{.*\}}", timeout_s).group(0)
    values = []
    for name in fields:
        found = re.search(rf"\b{name} : (-?\d+)", line)
        if found is None:
            raise MavproxyError(f"no {name} in {line!r}")
        values.append(int(found.group(1)))
    return tuple(values)


def wait_prearm_ok(mp: MavproxyDriver, budget: Budget, limit_s: float = 60.0) -> None:
    """Poll `status SYS_STATUS` until onboard_control_sensors_health has MAV_SYS_STATUS_PREARM_CHECK."""
    deadline = time.monotonic() + budget(limit_s)
    health = None
    while time.monotonic() < deadline:
        (health,) = status_field(mp, "SYS_STATUS", ("onboard_control_sensors_health",),
                                 max(0.5, min(5.0, deadline - time.monotonic())))
        if health & mavlink.MAV_SYS_STATUS_PREARM_CHECK:
            return
        time.sleep(1.0)
    raise MavproxyError(f"pre-arm check not healthy within {limit_s:g} s (last health {health:#x})\n{mp.tail()}")


def command_until(mp: MavproxyDriver, budget: Budget, command: str, ack: str, state: str, *, attempts: int = 4,
                  answer_s: float = 5.0, refused_pause_s: float = 2.0) -> int:
    """Type `command` until its COMMAND_ACK is ACCEPTED or MAVProxy shows the `state` it leads to.

    A refusal (DENIED, TEMPORARILY_REJECTED...) is typed again after a pause, silence at once (the
    command or its ACK was lost). Returns the output mark from before the successful attempt."""
    pattern = rf"{ACK.format(ack)}|(?P<state>{state})"
    answers = []
    for _ in range(attempts):
        mark = mp.send(command)
        try:
            found = mp.expect(pattern, budget(answer_s), since=mark)
        except MavproxyError:
            answers.append("no answer")
            continue
        if found.group("state") or found.group(1) == "ACCEPTED":
            return mark
        answers.append(found.group(1))
        time.sleep(refused_pause_s)
    raise MavproxyError(f"{command!r}: {answers}\n{mp.tail()}")


def upload(mp: MavproxyDriver, budget: Budget, mission_file, count: int, attempts: int = 3) -> None:
    """`wp load FILE` until the vehicle ACKs the whole upload (MISSION_ACK ACCEPTED after "Sent all N").

    MAVProxy does not restart an upload the vehicle has cancelled (its transfer timeout runs on the
    simulated clock: 5 s, 1.25 s of wall time at 4x), so the user's retyping is done here, and said."""
    failures = []
    for _ in range(attempts):
        mark = mp.send(f"wp load {mission_file}")
        mp.expect(rf"Loaded {count} waypoints from", budget(5.0), since=mark)
        # ERROR is the vehicle's answer to items that come after it cancelled: not this attempt's verdict
        found = mp.expect(r"Got MISSION_ACK: TYPE_MISSION: (?!ERROR\b)(\w+)", budget(20.0), since=mark)
        if found.group(1) == "ACCEPTED":
            mp.expect(rf"Sent all {count} waypoints", budget(1.0), since=mark)
            if failures:
                print(f"\nmission upload needed {len(failures) + 1} attempts: {failures}")
            return
        failures.append(found.group(1))
        time.sleep(2.0)  # let MAVProxy's late answers to the cancelled upload drain
    raise MavproxyError(f"mission upload failed {attempts} times: {failures}\n{mp.tail()}")


def wait_mission_complete(mp: MavproxyDriver, budget: Budget, since: int, last_seq: int, limit_s: float) -> str:
    """Until MISSION_ITEM_REACHED for `last_seq` shows, or (if that one datagram was lost) MISSION_CURRENT
    says seq `last_seq`, MISSION_STATE_COMPLETE. Returns how it was seen."""
    deadline = time.monotonic() + budget(limit_s)
    while True:
        try:
            mp.expect(rf"< MISSION_ITEM_REACHED \{{seq : {last_seq}\b", max(0.0, min(3.0, deadline - time.monotonic())),
                      since=since)
            return "MISSION_ITEM_REACHED"
        except MavproxyError:
            if time.monotonic() >= deadline:
                raise
        seq, state = status_field(mp, "MISSION_CURRENT", ("seq", "mission_state"), 3.0)
        if seq == last_seq and state == mavlink.MISSION_STATE_COMPLETE:
            return "MISSION_CURRENT"


@pytest.mark.parametrize("profile", ["ardupilot", "px4"])
def test_mavproxy_loads_lists_flies_and_lands_the_paper_mission(profile, sitl_process, tmp_path):
    mode_cmd, mode_ack, mode_name, land_cmd, land_ack, first_seq = PROFILES[profile]
    budget = Budget(CASE_BUDGET_S)
    # GIVEN the emulator at 4x real time with the chosen identity, waiting on a free port
    port = free_port()
    sitl = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}",
                         "--profile", profile, "--wipe"])
    # and the paper's four waypoints in a QGC WPL 110 file, home as item 0
    mission_file = tmp_path / "paper.waypoints"
    rows = wpl_110(mission_file, HOME, PAPER_WAYPOINTS_NEU_M, ACCEPTANCE_M)
    count, last_seq = len(rows), len(rows) - 1
    mp = MavproxyDriver(f"udpout:127.0.0.1:{port}", tmp_path, ["--streamrate=1"])
    try:
        # WHEN MAVProxy finds the vehicle
        mp.expect(r"online system 1", budget(30.0), since=0)
        mp.command("watch MISSION_ITEM_REACHED", r"Watching \['MISSION_ITEM_REACHED'\]", budget(5.0))
        # and loads the file: every item sent, the vehicle ACKs the whole upload
        upload(mp, budget, mission_file, count)
        # THEN `wp list` downloads the same items back (MAVProxy re-requests what it misses)
        mark = mp.send("wp list")
        mp.expect(rf"Requesting {count} waypoints", budget(10.0), since=mark)
        listed = mp.expect_all(WP_LINE.pattern, count, budget(20.0), since=mark)
        assert listed_mismatches(rows, listed) == [], mp.output(mark)
        # WHEN the vehicle is armable, it is armed and put into its mission mode at once
        # (COM_DISARM_PRFLT: an armed vehicle that does not take off disarms itself)
        wait_prearm_ok(mp, budget)
        arm_mark = command_until(mp, budget, "arm throttle", "COMPONENT_ARM_DISARM", ARMED)
        mode_mark = command_until(mp, budget, mode_cmd, mode_ack, rf"\b{mode_name}> |Mode {mode_name}\b", attempts=3)
        mp.expect(ARMED, budget(10.0), since=arm_mark)
        mp.expect(rf"\b{mode_name}> |Mode {mode_name}\b", budget(15.0), since=mode_mark)
        # THEN it flies the mission to its last item, every flown item in order: each one is shown
        # reached (MISSION_ITEM_REACHED) or passed (MISSION_CURRENT moved on to the next)
        how = wait_mission_complete(mp, budget, mode_mark, last_seq, 90.0)
        flight = mp.output(mode_mark).splitlines()
        reached = [int(m.group(1)) for m in map(REACHED.search, flight) if m]
        current = [int(m.group(1)) for m in map(CURRENT.search, flight) if m]
        assert reached == sorted(reached) and current == sorted(current), (reached, current)
        passed = set(reached) | {seq - 1 for seq in current} | {last_seq}
        assert set(range(first_seq, count)) <= passed, (reached, current, how)
        assert not re.search(r"\bDISARMED\b", mp.output(arm_mark)), "disarmed in flight:\n" + mp.tail()
        # WHEN it is told to land
        command_until(mp, budget, land_cmd, land_ack, r"\bLAND> |Mode LAND\b", attempts=3)
        # THEN it lands and disarms itself on the ground
        mp.expect(r"\bDISARMED\b", budget(60.0), since=arm_mark)
    except AssertionError as exc:  # MavproxyError included: add what the vehicle printed
        mp.close()
        raise AssertionError(f"{exc}\n--- slidequad-sitl ---\n{sitl.stop()}") from None
    finally:
        code = mp.close()
    assert code is not None  # MAVProxy ended (EOF on stdin, else terminated or killed)
    # and the emulator shut down cleanly with its summary
    assert "real-time factor" in sitl.stop()


def test_mavproxy_changealt_rewrites_items_with_a_partial_write(sitl_process, tmp_path):
    """`wp changealt` sends MISSION_WRITE_PARTIAL_LIST (MAVProxy lib/mission_item_protocol.py): an
    ardupilot-profile vehicle requests the range, replaces only those items and ACKs."""
    budget = Budget(CASE_BUDGET_S)
    # GIVEN an ardupilot-profile vehicle holding the paper's mission, listed by MAVProxy
    port = free_port()
    sitl = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}",
                         "--profile", "ardupilot", "--wipe"])
    mission_file = tmp_path / "paper.waypoints"
    rows = wpl_110(mission_file, HOME, PAPER_WAYPOINTS_NEU_M, ACCEPTANCE_M)
    count = len(rows)
    mp = MavproxyDriver(f"udpout:127.0.0.1:{port}", tmp_path, ["--streamrate=1"])
    try:
        mp.expect(r"online system 1", budget(30.0), since=0)
        upload(mp, budget, mission_file, count)
        mark = mp.send("wp list")
        mp.expect_all(WP_LINE.pattern, count, budget(20.0), since=mark)
        # WHEN the user changes item 2's altitude (MAVProxy writes items 2..3: its end index is one past)
        for _ in range(3):  # a lost datagram gets no answer: the user types it again
            mark = mp.send("wp changealt 2 7.5")
            mp.expect(r"Changed alt for WPs 2:2 to 7\.5", budget(5.0), since=mark)
            try:
                found = mp.expect(r"Got MISSION_ACK: TYPE_MISSION: (\w+)", budget(10.0), since=mark)
                break
            except MavproxyError:
                continue
        else:
            raise MavproxyError(f"no MISSION_ACK for the partial write\n{mp.tail()}")
        # THEN the vehicle ACKs it
        assert found.group(1) == "ACCEPTED", mp.output(mark)
        # AND a fresh download shows item 2 at 7.5 m and every other item as uploaded
        mark = mp.send("wp list")
        mp.expect(rf"Requesting {count} waypoints", budget(10.0), since=mark)
        listed = mp.expect_all(WP_LINE.pattern, count, budget(20.0), since=mark)
        expected = [row[:10] + (7.5,) + row[11:] if row[0] == 2 else row for row in rows]
        assert listed_mismatches(expected, listed) == [], mp.output(mark)
    except AssertionError as exc:
        mp.close()
        raise AssertionError(f"{exc}\n--- slidequad-sitl ---\n{sitl.stop()}") from None
    finally:
        mp.close()
    assert "real-time factor" in sitl.stop()
