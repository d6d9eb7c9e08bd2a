"""What the estimator costs per simulated second at the firmware's rates, for each backend, and how
accurate it is in flight.

    python bench/bench_estimator.py [--seconds S] [--repeats R] [--backend python|numba|both]
                                    [--seed N] [--no-accuracy | --accuracy-only]

Cost.
The messages are those of a vehicle circling at 1 m/s, 1 m up, sampled by the simulated sensors at
the firmware's rates and fed in its order (firmware_sim.runtime.firmware `_estimator`, then `_commander`):
each 4 ms cycle update_imu, fuse_gps / fuse_baro / fuse_mag when a sample is new (GPS 10 Hz, baro
and mag 50 Hz), state; every tenth cycle status (25 Hz). Each repeat runs a fresh estimator per
backend, the backends alternating, twice: once timing each 0.2 s of simulated time (50 cycles,
the same mix of calls in each) as a whole, for the total per simulated second as the median of
those chunks (robust to the preemptions of a shared machine), and once timing every call, for
the median and mean of each and its share of a simulated second. Figures are medians over the
repeats; the first second (alignment, the first fix) is left out.

Accuracy (the estimator figures of docs/design.md). Two flights through the whole runtime in lockstep
(`firmware_sim.sitl.Sitl`, default parameters, `--seed`): 5 s armed at idle on the ground (the
filter aligns and learns the gyro bias), take-off to 1 m, then 32 s of hover; and the same start,
6 s of hover, then two laps of the paper's figure-eight (`slidequad_fc.trajectories.FigureEight`).
The controller flies on ground truth with the paper's +-2 deg roll/pitch noise (SIM_TRUTH_EST=1,
SIM_TRUTH_NOISE=2), so the flight does not depend on the filter, while the firmware's own EKF runs
open loop on the simulated sensors, as always. A probe task after the control tasks compares the
EKF's `vehicle_state` with the plant's truth at 50 Hz from take-off on: attitude error (the angle
of q_est^-1 q_true), tilt error (the angle between the estimated and true gravity directions in
body axes, heading left out), horizontal position, height and velocity errors, RMS and maximum.
Prints the load average at the start and at the end.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

from firmware_sim.runtime.firmware import ATTITUDE_RATE_HZ, BARO_MAG_RATE_HZ, COMMANDER_RATE_HZ, GPS_RATE_HZ
from firmware_sim.runtime.scheduler import Task
from firmware_sim.sim.sensors import PARAMS as SENSOR_PARAMS
from firmware_sim.sim.sensors import SensorSuite
from firmware_sim.sitl import Sitl, SitlConfig
from slidequad_fc.estimator import PARAMS as ESTIMATOR_PARAMS
from slidequad_fc.estimator import Estimator
from slidequad_fc.frames import GRAVITY_MPS2, euler_from_quat, quat_from_euler, rotate_ned_to_body
from slidequad_fc.geodesy import GeodeticPoint
from slidequad_fc.messages import TrajectorySetpoint, VehicleState
from slidequad_fc.params import ParamStore
from slidequad_fc.trajectories import FigureEight

HOME = GeodeticPoint(47.397742, 8.545594, 488.0)
SPEED_MPS, RADIUS_M = 1.0, 2.0
CYCLE_US = 1_000_000 // ATTITUDE_RATE_HZ  # the estimator task's period (the task table's rate)
# the sensor tasks and the commander (which asks the status) of the task table
BARO_MAG_US, GPS_US, STATUS_US = (1_000_000 // hz for hz in (BARO_MAG_RATE_HZ, GPS_RATE_HZ, COMMANDER_RATE_HZ))
SKIP_US = 1_000_000                  # alignment and the first fix: not the steady cost
CHUNK_US = 200_000                   # a whole number of periods of every call
CALLS = ("update_imu", "fuse_gps", "fuse_baro", "fuse_mag", "state", "status")


def _truth(t_us: int) -> tuple[VehicleState, tuple[float, float, float]]:
    """A coordinated circle: tilted into the turn so the thrust supplies the centripetal force."""
    w = SPEED_MPS / RADIUS_M
    a = w * t_us * 1e-6
    accel = SPEED_MPS * w
    roll = math.atan2(accel, GRAVITY_MPS2)
    yaw = a + 0.5 * math.pi
    q = quat_from_euler(roll, 0.0, yaw)
    roll, pitch, yaw = euler_from_quat(*q)
    state = VehicleState(t_us, (RADIUS_M * math.cos(a), RADIUS_M * math.sin(a), -1.0),
                         (-SPEED_MPS * math.sin(a), SPEED_MPS * math.cos(a), 0.0), q,
                         (0.0, w * math.sin(roll), w * math.cos(roll)), roll, pitch, yaw)
    return state, (0.0, 0.0, -math.hypot(accel, GRAVITY_MPS2))


def _calls(seconds: float) -> list[tuple[int, str, object]]:
    """(cycle time [us], method name, argument) in the firmware's order."""
    suite = SensorSuite(ParamStore(SENSOR_PARAMS).values(), HOME, seed=1)
    out = []
    for t_us in range(0, round(seconds * 1e6), CYCLE_US):
        state, force = _truth(t_us)
        out.append((t_us, "update_imu", suite.imu.sample(state, force, t_us)))
        if t_us % GPS_US == 0:
            gps = suite.gps.sample(state, t_us)
            if gps is not None:
                out.append((t_us, "fuse_gps", gps))
        if t_us % BARO_MAG_US == 0:
            out.append((t_us, "fuse_baro", suite.baro.sample(state, t_us)))
            out.append((t_us, "fuse_mag", suite.mag.sample(state, t_us)))
        out.append((t_us, "state", t_us))
        if t_us % STATUS_US == 0:
            out.append((t_us, "status", t_us))
    return out


def _estimator(backend: str) -> Estimator:
    estimator = Estimator(ParamStore(ESTIMATOR_PARAMS).values(), HOME, backend=backend)
    assert estimator.backend == backend
    return estimator


def _per_second_us(calls, backend: str) -> float:
    """Microseconds per simulated second: the median over the chunks after SKIP_US."""
    estimator = _estimator(backend)
    chunks: dict[int, list] = {}
    for t_us, name, argument in calls:
        chunks.setdefault(t_us // CHUNK_US, []).append((getattr(estimator, name), argument))
    spent = []
    clock = time.perf_counter
    for index, chunk in chunks.items():
        start = clock()
        for method, argument in chunk:
            method(argument)
        if index * CHUNK_US >= SKIP_US:
            spent.append(clock() - start)
    return statistics.median(spent) * 1e6 * 1e6 / CHUNK_US


def _per_call_us(calls, backend: str) -> dict[str, list[float]]:
    """Microseconds of each call after SKIP_US, by method."""
    estimator = _estimator(backend)
    bound = [(getattr(estimator, name), name, argument, t_us >= SKIP_US) for t_us, name, argument in calls]
    times: dict[str, list[float]] = {name: [] for name in CALLS}
    clock = time.perf_counter
    for method, name, argument, counted in bound:
        start = clock()
        method(argument)
        elapsed = clock() - start
        if counted:
            times[name].append(elapsed * 1e6)
    return times


# ----------------------------------------------------------------------------- accuracy in flight
GROUND_S = 5.0                   # armed at idle on the ground before take-off
PROBE_RATE_HZ = 50               # comparisons per second
BELOW_GROUND = TrajectorySetpoint(0, (0.0, 0.0, 1.0))  # keeps the thrust below the weight
HOVER = TrajectorySetpoint(0, (0.0, 0.0, -1.0))
ERRORS = ("attitude_deg", "tilt_deg", "horizontal_m", "height_m", "velocity_mps")
LEVEL = (1.0, 0.0, 0.0, 0.0)


def _tilt_rad(a, b) -> float:
    za, zb = rotate_ned_to_body(*a, 0.0, 0.0, 1.0), rotate_ned_to_body(*b, 0.0, 0.0, 1.0)
    return math.acos(max(-1.0, min(1.0, sum(x * y for x, y in zip(za, zb)))))


def _errors(est: VehicleState, true: VehicleState) -> tuple[float, ...]:
    dot = abs(sum(x * y for x, y in zip(est.q, true.q)))
    dp = [a - b for a, b in zip(est.position_ned_m, true.position_ned_m)]
    dv = [a - b for a, b in zip(est.velocity_ned_mps, true.velocity_ned_mps)]
    return (math.degrees(2.0 * math.acos(min(1.0, dot))), math.degrees(_tilt_rad(est.q, true.q)),
            math.hypot(dp[0], dp[1]), abs(dp[2]), math.sqrt(sum(x * x for x in dv)),
            math.degrees(_tilt_rad(LEVEL, true.q)))


def fly(hover_s: float, laps: int, seed: int) -> list[tuple[float, ...]]:
    """One flight (see the module's docstring); the errors of every probe tick after take-off."""
    trajectory = FigureEight()
    take_off_us = round(GROUND_S * 1e6)
    tracking_us = take_off_us + round(hover_s * 1e6)
    end_us = tracking_us + round(laps * trajectory.period_s * 1e6)
    rows = []
    with Sitl(SitlConfig(timing="lockstep", seed=seed, params={"SIM_TRUTH_EST": 1.0, "SIM_TRUTH_NOISE": 2.0})) as sitl:
        bus = sitl.firmware.bus

        def probe(now_us: int) -> None:
            if now_us >= take_off_us:
                rows.append(_errors(bus.latest("vehicle_state"), bus.latest("vehicle_state_groundtruth")))

        def setpoint(now_us: int, state) -> TrajectorySetpoint:
            if now_us >= tracking_us:
                return trajectory.setpoint((now_us - tracking_us) * 1e-6, now_us)
            return HOVER if now_us >= take_off_us else BELOW_GROUND
        sitl.add_task(Task("accuracy_probe", probe, PROBE_RATE_HZ, 1000, 90))
        sitl.firmware.setpoint_source = setpoint
        sitl.run_for(CYCLE_US * 1e-6)
        assert sitl.firmware.arm(sitl.now_us(), force=True).accepted  # before the EKF has aligned
        sitl.run_until(end_us + 1)
    return rows


def accuracy(seed: int) -> None:
    print(f"\nEKF accuracy in flight (seed {seed}, controller on truth + 2 deg noise, EKF open loop, "
          f"from take-off, {PROBE_RATE_HZ} Hz)")
    print(f"{'flight':22s} " + " ".join(f"{name + ' rms/max':>21s}" for name in ERRORS) + "  true tilt max deg")
    for name, hover_s, laps in (("hover 32 s", 32.0, 0), ("figure-eight, 2 laps", 6.0, 2)):
        rows = fly(hover_s, laps, seed)
        columns = list(zip(*rows))
        cells = []
        for column in columns[:len(ERRORS)]:
            rms = math.sqrt(statistics.fmean(x * x for x in column))
            cells.append(f"{rms:.3f}/{max(column):.3f}")
        print(f"{name:22s} " + " ".join(f"{cell:>21s}" for cell in cells) + f"  {max(columns[-1]):17.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per repeat")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--backend", choices=("python", "numba", "both"), default="both")
    parser.add_argument("--seed", type=int, default=1, help="seed of the accuracy flights")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--no-accuracy", action="store_true", help="time the estimator only")
    which.add_argument("--accuracy-only", action="store_true", help="fly the accuracy flights only")
    args = parser.parse_args()
    print(f"load average at start {_loadavg()}")
    if not args.accuracy_only:
        cost(args)
    if not args.no_accuracy:
        accuracy(args.seed)
    print(f"load average at end {_loadavg()}")


def _loadavg() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def cost(args) -> None:
    backends = ("python", "numba") if args.backend == "both" else (args.backend,)
    calls = _calls(args.seconds)
    counted_s = (args.seconds * 1e6 - SKIP_US) * 1e-6
    for backend in backends:  # compile or load the kernels before any clock runs
        _estimator(backend)
    totals: dict[str, list[float]] = {backend: [] for backend in backends}
    runs: dict[str, list[dict[str, list[float]]]] = {backend: [] for backend in backends}
    for repeat in range(args.repeats):
        for backend in (backends if repeat % 2 == 0 else backends[::-1]):
            totals[backend].append(_per_second_us(calls, backend))
            runs[backend].append(_per_call_us(calls, backend))
    print(f"{args.repeats} repeats of {args.seconds:g} simulated s (the first {SKIP_US * 1e-6:g} s left out), "
          f"firmware rates: update_imu and state {1_000_000 // CYCLE_US} Hz, baro and mag "
          f"{1_000_000 // BARO_MAG_US} Hz, GPS {1_000_000 // GPS_US} Hz, status {1_000_000 // STATUS_US} Hz")
    for backend in backends:
        print(f"\nbackend {backend}")
        print(f"{'call':12s} {'calls/s':>8s} {'median us':>10s} {'mean us':>8s} {'us per sim s':>13s}")
        for name in CALLS:
            samples = [run[name] for run in runs[backend]]
            median_us = statistics.median(map(statistics.median, samples))
            mean_us = statistics.median(map(statistics.fmean, samples))
            share = statistics.median(sum(s) / counted_s for s in samples)
            print(f"{name:12s} {len(samples[0]) / counted_s:8.0f} {median_us:10.2f} {mean_us:8.2f} {share:13.0f}")
        total = statistics.median(totals[backend])
        print(f"{'total':12s} {'':8s} {'':10s} {'':8s} {total:13.0f}   ({total * 1e-4:.2f} % of real time, "
              f"{total * CYCLE_US * 1e-6:.1f} us per {CYCLE_US / 1000:g} ms cycle; repeats "
              f"{min(totals[backend]):.0f}..{max(totals[backend]):.0f})")


if __name__ == "__main__":
    main()
