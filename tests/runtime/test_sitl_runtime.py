"""The whole runtime: lockstep determinism, boot state, real-time pacing bookkeeping, the CLI."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading

import pytest
from tests.runtime.fake_wall import FakeWall

from firmware_sim import sitl_cli
from firmware_sim.runtime import plant_runner
from firmware_sim.runtime.pacing import FREE_RUNNING, LOCKSTEP, PACED, WallPacer
from firmware_sim.runtime.scheduler import Task
from firmware_sim.sitl import PACE_CHECK_RATE_HZ, Sitl, SitlConfig
from slidequad_fc.messages import TrajectorySetpoint

TRACE_RATE_HZ = 100


def task_table_rates(sitl: Sitl, extra: dict[str, int] | None = None) -> dict[str, int]:
    """Every task's rate [Hz] as the vehicle's task table declares it (not as the summary reports it):
    the firmware's table, the vehicle's pace monitor, and the tasks a test added."""
    rates = {task.name: task.rate_hz for task in sitl.firmware.tasks()}
    rates["pace_monitor"] = PACE_CHECK_RATE_HZ
    rates.update(extra or {})
    return rates


def assert_every_release_ran_once(summary: dict, rates: dict[str, int], seconds: float) -> None:
    """Each task of the table ran once for each of its releases in [0, seconds) of a run from boot
    (at 0, 1/rate, 2/rate, ...: rate x seconds of them, rounded up), at the table's rate, none skipped."""
    by_task = {t["task"]: t for t in summary["tasks"]}
    assert sorted(by_task) == sorted(rates)
    duration_us = round(seconds * 1e6)
    for name, rate_hz in rates.items():
        task, period_us = by_task[name], 1_000_000 // rate_hz
        releases = -(-duration_us // period_us)
        assert (task["rate_hz"], task["runs"], task["skipped"]) == (rate_hz, releases, 0), task
    assert summary["skipped_releases"] == 0


def fly_and_trace(seed: int, seconds: float = 4.0, timing: str = LOCKSTEP, speedup: float = 1.0,
                  during=contextlib.nullcontext) -> list[tuple]:
    """Arm on the estimator after 3 s on the ground, climb to 1 m, trace truth at 100 Hz."""
    trace = []
    with Sitl(SitlConfig(timing=timing, speedup=speedup, seed=seed)) as sitl:
        sitl.add_task(Task("trace", lambda now: trace.append(tuple(sitl.plant.state)), TRACE_RATE_HZ, 500, 90))
        with during():
            sitl.run_for(3.0)
            sitl.firmware.setpoint_source = lambda now_us, state: TrajectorySetpoint(now_us, (0.3, 0.0, -1.0))
            sitl.firmware.arm(sitl.now_us())
            sitl.run_for(seconds)
        summary = sitl.summary()
        rates = task_table_rates(sitl, {"trace": TRACE_RATE_HZ})
    assert summary["sim_time_s"] == 3 + seconds
    assert_every_release_ran_once(summary, rates, 3 + seconds)
    return trace


@contextlib.contextmanager
def cpu_hog_thread():
    """A thread that wants the CPU (and the GIL) all the time, as a busy neighbour would."""
    stop = threading.Event()

    def spin():
        n = 0
        while not stop.is_set():
            n += 1
    hog = threading.Thread(target=spin, daemon=True)
    hog.start()
    try:
        yield
    finally:
        stop.set()
        hog.join(timeout=5.0)


def test_lockstep_runs_are_bit_for_bit_repeatable_and_the_seed_matters():
    first, again, other = fly_and_trace(7), fly_and_trace(7), fly_and_trace(8)
    assert len(first) == len(again) == 700
    assert first == again
    assert first != other
    # and the vehicle really flew: it climbed to about 1 m on the estimate
    assert first[-1][2] < -0.8


def test_flat_out_and_paced_at_1x_and_at_3x_fly_the_same_flight_bit_for_bit():
    flat_out = fly_and_trace(5, seconds=2.0)
    # held to the wall clock, at two speeds: the same alternation, so the same flight
    assert fly_and_trace(5, seconds=2.0, timing=PACED, speedup=1.0) == flat_out
    assert fly_and_trace(5, seconds=2.0, timing=PACED, speedup=3.0) == flat_out


def test_a_paced_vehicle_beside_a_cpu_hog_slows_down_but_skips_no_release_and_flies_the_same_flight():
    # GIVEN the flight flown flat out
    reference = fly_and_trace(3, seconds=1.5)
    # WHEN it is flown paced at 1x while another thread of the process spins for the CPU and the GIL
    # THEN no release of any task is skipped (fly_and_trace counts them) and the flight is the same, bit for bit
    assert fly_and_trace(3, seconds=1.5, timing=PACED, during=cpu_hog_thread) == reference


def test_the_vehicle_boots_disarmed_at_rest_on_the_ground_and_the_estimator_aligns():
    with Sitl(SitlConfig(timing="lockstep", seed=1)) as sitl:
        sitl.run_for(5.0)
        bus = sitl.firmware.bus
        assert not bus.latest("vehicle_status").armed
        assert sitl.plant.on_ground and sitl.plant.rotor_speeds() == (0.0, 0.0, 0.0, 0.0)
        assert bus.latest("actuator_command").rotor_speed_radps == (0.0, 0.0, 0.0, 0.0)
        status = bus.latest("estimator_status")
        assert status.attitude_valid and status.position_valid
        estimate, truth = bus.latest("vehicle_state"), bus.latest("vehicle_state_groundtruth")
        assert max(abs(a - b) for a, b in zip(estimate.position_ned_m, truth.position_ned_m)) < 1.0


def test_a_paced_run_releases_every_task_of_the_table_exactly_and_holds_the_factor_asked(monkeypatch):
    # GIVEN the vehicle paced at 2x, its pacer and pace meter on a fake wall clock (wall time passes
    #       only in the pacer's sleeps, so the run is exact and independent of the machine's load)
    wall = FakeWall()
    monkeypatch.setattr(plant_runner, "WallPacer", lambda speedup: WallPacer(speedup, wall, wall.sleep))
    with Sitl(SitlConfig(timing=PACED, speedup=2.0, seed=2)) as sitl:
        # WHEN it runs for 4 simulated seconds
        sitl.run_for(4.0)
        summary = sitl.summary()
        rates = task_table_rates(sitl)
        meter = sitl.runner.meter
    # THEN every task of the table ran exactly rate x 4 s times, and not one release was skipped
    assert summary["timing"] == PACED and summary["speedup_requested"] == 2.0
    assert summary["sim_time_s"] == 4.0
    assert_every_release_ran_once(summary, rates, 4.0)
    # AND simulated time was held to the fake wall at 2x: 4 s took 2 s of wall time, less than the
    #     lead the pacer allows (one quantum, plus the first 4 ms frame, which starts the pace unpaid),
    #     slept a whole quantum at a time, never re-anchored
    frame_ns = 4000 * 1000 // 2
    assert 0 <= 2_000_000_000 - wall.ns < WallPacer.QUANTUM_NS + frame_ns
    assert set(wall.slept_ns) == {WallPacer.QUANTUM_NS} and sum(wall.slept_ns) == wall.ns
    assert summary["pace_dilations"] == 0
    # AND the meter's achieved factor over its closed one-second wall window is the 2x asked for
    #     (2.004: the unpaid first frame, 4 ms of simulated time, falls in that window)
    assert meter.factor == pytest.approx(2.0, abs=0.005) and meter.slow_windows == 0


def test_a_free_running_run_accounts_for_every_release_run_or_skipped():
    # GIVEN the stack free-running on the wall clock at 10x for one simulated second
    with Sitl(SitlConfig(timing=FREE_RUNNING, speedup=10.0, seed=2)) as sitl:
        sitl.run_for(1.0)
        summary = sitl.summary()
    # THEN every release of every task in the second asked for was either run or counted as
    #      skipped (none lost, none doubled), whatever the machine's load, and every task ran. A late tick
    #      near the end may also account for releases past the second, up to the run's end, which is read
    #      from the clock after the final sleep (a loaded machine may oversleep it by milliseconds).
    #      How many are skipped depends on the load, so it is not bounded here: that the late path runs
    #      every release it can and skips only missed ones is checked exactly on a fake clock
    #      (tests/runtime/test_scheduler.py), and a paced run's exact counts above.
    for task in summary["tasks"]:
        accounted = task["runs"] + task["skipped"]
        assert 1.0 * task["rate_hz"] - 1 <= accounted <= summary["sim_time_s"] * task["rate_hz"] + 1, task
        assert task["runs"] > 0, task
    assert summary["sim_time_s"] >= 1.0 and summary["timing"] == FREE_RUNNING


def test_cli_runs_a_lockstep_duration_and_prints_a_summary(capsys, tmp_path):
    assert sitl_cli.main(["--lockstep", "--duration", "2", "--status-interval", "0", "--json-summary",
                          "--no-mavlink", "--state-dir", str(tmp_path),
                          "--seed", "4", "--param", "SQ_CTRL_MODE=1", "--home=-35.36,149.16,584"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert "on the ground, disarmed, at -35.3600000 149.1600000 584.0 m; lockstep (flat out), seed 4" in out[0]
    summary = json.loads(out[-1])
    assert summary["sim_time_s"] == pytest.approx(2.0, abs=0.002)
    runs = {t["task"]: t["runs"] for t in summary["tasks"]}
    assert runs["sensors_imu"] == 500 and runs["position_control"] == 250 and runs["sensors_gps"] == 20


def test_cli_stats_after_leaves_the_warm_up_out_of_the_summary(capsys, tmp_path):
    # GIVEN a 2 s lockstep run whose first 0.5 s are a warm-up
    assert sitl_cli.main(["--lockstep", "--duration", "2", "--stats-after", "0.5", "--status-interval", "0",
                          "--json-summary", "--no-mavlink", "--no-log", "--state-dir", str(tmp_path)]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    # THEN the summary covers the last 1.5 s only, and the run still lasted 2 s in all
    assert summary["sim_time_s"] == pytest.approx(1.5, abs=0.002)
    runs = {t["task"]: t["runs"] for t in summary["tasks"]}
    assert runs["sensors_imu"] == 375 and runs["sensors_gps"] == 15
    assert summary["cpu_percent"] > 0


@pytest.mark.parametrize("argv, message", [
    (["--duration", "2", "--stats-after", "2"], "--stats-after must be shorter than --duration"),
    (["--param", "MPC_XY_P=-3"], "MPC_XY_P"),
    (["--param", "NO_SUCH_PARAM=1"], "unknown parameter"),
])
def test_cli_refuses_bad_parameters_clearly(capsys, tmp_path, argv, message):
    assert sitl_cli.main(["--lockstep", "--duration", "1", "--no-mavlink", "--state-dir", str(tmp_path), *argv]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["--home", "95,0,0"], ["--home", "1,2"], ["--speedup", "0"],
                                  ["--lockstep", "--speedup", "2"]])
def test_cli_rejects_bad_flags(argv):
    with pytest.raises(SystemExit) as info:
        sitl_cli.main(argv)
    assert info.value.code == 2


def test_ctrl_c_ends_a_real_time_run_cleanly(tmp_path):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "firmware_sim.sitl_cli", "--status-interval", "0.2",
                             "--no-mavlink", "--state-dir", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        lines = [proc.stdout.readline() for _ in range(2)]  # the banner, then a status line
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "DISARMED" in lines[1]
    assert "real-time factor" in out and "sensors_imu" in out
