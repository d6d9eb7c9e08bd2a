"""What the estimator costs per simulated second at the firmware's rates, for each backend.

    python bench/bench_estimator.py [--seconds S] [--repeats R] [--backend python|numba|both]

The messages are those of a vehicle circling at 1 m/s, 1 m up, sampled by the simulated sensors at
the firmware's rates and fed in its order (firmware_sim.runtime.firmware `_estimator`, then `_commander`):
each 4 ms cycle update_imu, fuse_gps / fuse_baro / fuse_mag when a sample is new (GPS 10 Hz, baro
and mag 50 Hz), state; every tenth cycle status (25 Hz). Each repeat runs a fresh estimator per
backend, the backends alternating, twice: once timing each 0.2 s of simulated time (50 cycles,
the same mix of calls in each) as a whole, for the total per simulated second as the median of
those chunks (robust to the preemptions of a shared machine), and once timing every call, for
the median and mean of each and its share of a simulated second. Figures are medians over the
repeats; the first second (alignment, the first fix) is left out.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

from firmware_sim.sim.sensors import PARAMS as SENSOR_PARAMS
from firmware_sim.sim.sensors import SensorSuite
from slidequad_fc.estimator import PARAMS as ESTIMATOR_PARAMS
from slidequad_fc.estimator import Estimator
from slidequad_fc.frames import GRAVITY_MPS2, euler_from_quat, quat_from_euler
from slidequad_fc.geodesy import GeodeticPoint
from slidequad_fc.messages import VehicleState
from slidequad_fc.params import ParamStore

HOME = GeodeticPoint(47.397742, 8.545594, 488.0)
SPEED_MPS, RADIUS_M = 1.0, 2.0
CYCLE_US = 4000                      # the estimator task: 250 Hz
BARO_MAG_US, GPS_US, STATUS_US = 20_000, 100_000, 40_000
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per repeat")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--backend", choices=("python", "numba", "both"), default="both")
    args = parser.parse_args()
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
          f"firmware rates: update_imu and state 250 Hz, baro and mag 50 Hz, GPS 10 Hz, status 25 Hz; "
          f"load average {os.getloadavg()[0]:.2f}")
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
              f"{total * CYCLE_US * 1e-6:.1f} us per 4 ms cycle; repeats "
              f"{min(totals[backend]):.0f}..{max(totals[backend]):.0f})")


if __name__ == "__main__":
    main()
