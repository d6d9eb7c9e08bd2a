"""CPU cost of the controller cascade per simulated second: its four calls at the firmware's rates.

    python bench/bench_cascade.py [--seconds S] [--repeats R] [--reference-commit COMMIT]

Records every Cascade call of a lockstep SITL flight (seed 1, the controller on the EKF, encoder
noise): 3 s on the ground, then a climb, a 7 m step with a yaw step (tilt limit, saturated PIDs), a
step back across yaw +-pi and a figure-eight with feed-forward, with control-mode switches
(combined, arm_only, conventional), gain and limit changes, and a disarm and re-arm in the air.
Then replays the recorded calls, in order, through each variant, alternating the variants every
repeat (the machine's drift hits all alike), and times each call. Prints, per variant, the mean
call of update_mass_properties and update_position (125 Hz), update_attitude and update_arms
(250 Hz; the task table's rates, imported from firmware_sim.runtime.firmware), and their sum at
those rates: microseconds of CPU per simulated second. Each figure is the median over the
repeats (with the range of the repeats' sums, and the median of each repeat's own ratio to the
first variant, which drift between repeats spares); a repeat's mean leaves out calls over 10x
its median, which the OS interrupted. Outputs are compared message by
message, to the last bit, against the first variant. A last row times building the returned
messages again, alone (slidequad_fc.messages' constructors): the floor under any cascade.

Variants: the current Cascade on each backend ("python": the loop objects; "numba": the compiled
kernels), and with --reference-commit, the cascade modules (cascade, position_control,
attitude_control, mixer, pid, airframe) of that commit, copied from git into a temporary package.
"""

from __future__ import annotations

import argparse
import importlib
import math
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from firmware_sim.runtime.firmware import ARM_RATE_HZ, ATTITUDE_RATE_HZ, POSITION_RATE_HZ
from firmware_sim.sitl import Sitl, SitlConfig
from slidequad_fc.messages import TrajectorySetpoint

# the rates of the tasks that make these calls (firmware_sim.runtime.firmware: mass_properties runs
# at the position rate)
RATES_HZ = {"update_mass_properties": POSITION_RATE_HZ, "update_position": POSITION_RATE_HZ,
            "update_attitude": ATTITUDE_RATE_HZ, "update_arms": ARM_RATE_HZ}
CALLS = ("set_params", "reset") + tuple(RATES_HZ)
MODULES = ("cascade", "position_control", "attitude_control", "mixer", "pid", "airframe")
REPO = Path(__file__).resolve().parents[1]
MESSAGES_ALONE = "messages alone"
# (seconds after arming, parameter, value): mode switches, a gain, a lower rotor ceiling, a shorter stroke
PARAM_SCRIPT = ((8, "SQ_CTRL_MODE", 1.0), (14, "SQ_CTRL_MODE", 0.0), (20, "SQ_CTRL_MODE", 2.0),
                (28, "MC_ROLL_P", 140.0), (30, "SQ_CTRL_MODE", 1.0), (36, "SQ_CTRL_MODE", 0.0),
                (40, "CA_W_MAX", 240.0), (44, "SQ_CTRL_MODE", 2.0), (48, "CA_ARM_STROKE", 0.03),
                (52, "SQ_CTRL_MODE", 1.0))


def _setpoints(t0_us: int):
    def source(now_us: int, state) -> TrajectorySetpoint:
        t = (now_us - t0_us) * 1e-6
        if t < 6.0:
            return TrajectorySetpoint(now_us, (0.0, 0.0, -1.5))
        if t < 12.0:
            return TrajectorySetpoint(now_us, (6.0, -4.0, -3.0), yaw_rad=3.1)
        if t < 18.0:
            return TrajectorySetpoint(now_us, (0.0, 0.0, -1.5), yaw_rad=-3.1)
        w = 2.0 * math.pi / 8.0
        s, c, s2, c2 = math.sin(w * t), math.cos(w * t), math.sin(2 * w * t), math.cos(2 * w * t)
        return TrajectorySetpoint(now_us, (2.0 * s, 1.5 * s2, -2.0), (2.0 * w * c, 3.0 * w * c2, 0.0),
                                  (-2.0 * w * w * s, -6.0 * w * w * s2, 0.0), 0.5 * s)
    return source


def record_flight(seconds: float) -> tuple[dict[str, float], list[tuple[str, tuple]]]:
    """The parameters at boot and every Cascade call (name, arguments) of the scripted flight."""
    calls: list[tuple[str, tuple]] = []
    with Sitl(SitlConfig(timing="lockstep", seed=1)) as sitl:
        firmware = sitl.firmware
        cascade = firmware.cascade
        boot_params = dict(sitl.store.values())
        for name in CALLS:
            def recorded(*args, _call=getattr(cascade, name), _name=name):
                calls.append((_name, tuple(dict(a) if isinstance(a, dict) else a for a in args)))
                return _call(*args)
            setattr(cascade, name, recorded)
        sitl.run_for(3.0)
        t0_us = sitl.now_us()
        firmware.setpoint_source = _setpoints(t0_us)
        firmware.arm(t0_us)
        t = 0.0
        for at_s, name, value in PARAM_SCRIPT:
            if at_s < seconds:
                sitl.run_for(at_s - t)
                t = at_s
                sitl.store.set(name, value)
        sitl.run_for(max(0.0, seconds - t))
        firmware.disarm(sitl.now_us(), force=True)  # a fall, then re-arming in the air: reset and recovery
        sitl.run_for(0.6)
        firmware.arm(sitl.now_us(), force=True)
        sitl.run_for(2.0)
    return boot_params, calls


def reference_package(commit: str, directory: Path) -> str:
    """Copy the cascade modules of `commit` into a package in `directory`; return its name."""
    package = "reference_fc"
    root = directory / package
    root.mkdir()
    (root / "__init__.py").write_text("")
    own = re.compile(r"from slidequad_fc\.(" + "|".join(MODULES) + r") import")
    for module in MODULES:
        source = subprocess.run(["git", "-C", str(REPO), "show", f"{commit}:slidequad_fc/{module}.py"],
                                check=True, capture_output=True, text=True).stdout
        (root / f"{module}.py").write_text(own.sub(rf"from {package}.\1 import", source))
    sys.path.insert(0, str(directory))
    return package


def _flat(value):
    if isinstance(value, tuple):
        return tuple(_flat(v) for v in value)
    if hasattr(value, "__slots__") and not isinstance(value, (int, float)):
        return tuple(_flat(getattr(value, name)) for name in value.__slots__)
    return value


def replay(make_cascade, boot_params, calls, outputs: list | None = None) -> dict[str, list[int]]:
    """Run the recorded calls through a fresh cascade; the nanoseconds of every call, by name.
    `outputs` receives (name, returned message) of every call."""
    cascade = make_cascade(boot_params)
    times: dict[str, list[int]] = {name: [] for name in CALLS}
    clock = time.perf_counter_ns
    for name, args in calls:
        method = getattr(cascade, name)
        start = clock()
        out = method(*args)
        times[name].append(clock() - start)
        if outputs is not None:
            outputs.append((name, out))
    return times


def rebuild_messages(outputs) -> dict[str, list[int]]:
    """The nanoseconds of building each returned message again from its fields: the part of a
    call that is slidequad_fc.messages' constructors, whatever the cascade computes."""
    times: dict[str, list[int]] = {name: [] for name in RATES_HZ}
    clock = time.perf_counter_ns
    for name, message in outputs:
        if name in times:
            cls, fields = type(message), tuple(getattr(message, slot) for slot in message.__slots__)
            start = clock()
            cls(*fields)
            times[name].append(clock() - start)
    return times


def _uninterrupted_mean(times_ns: list[int]) -> float:
    """The mean of the calls the OS did not interrupt (those under 10x the median)."""
    limit = 10 * statistics.median(times_ns)
    kept = [t for t in times_ns if t < limit]
    return sum(kept) / len(kept)


def _timer_overhead_ns() -> float:
    clock = time.perf_counter_ns
    samples = []
    for _ in range(20000):
        start = clock()
        samples.append(clock() - start)
    return statistics.median(samples)


def _loadavg() -> str:
    try:
        return Path("/proc/loadavg").read_text().strip()
    except OSError:
        return "n/a"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="flight after arming, before the disarm [s]")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--reference-commit", help="also time the cascade of this commit (e.g. an older HEAD)")
    args = parser.parse_args()
    print(f"load average at start: {_loadavg()}")
    from slidequad_fc import cascade_kernel
    from slidequad_fc.airframe import Airframe
    from slidequad_fc.cascade import Cascade
    variants = {}
    with tempfile.TemporaryDirectory() as scratch:
        if args.reference_commit:
            package = reference_package(args.reference_commit, Path(scratch))
            ref_cascade = importlib.import_module(f"{package}.cascade").Cascade
            ref_airframe = importlib.import_module(f"{package}.airframe").Airframe.from_geometry()
            variants[f"reference {args.reference_commit}"] = lambda p: ref_cascade(p, ref_airframe)
        airframe = Airframe.from_geometry()
        variants["python"] = lambda p: Cascade(p, airframe, backend="python")
        if cascade_kernel.NUMBA_AVAILABLE:
            variants["numba"] = lambda p: Cascade(p, airframe, backend="numba")
        else:
            print("numba is not installed: no compiled backend to time")
        start = time.perf_counter()
        boot_params, calls = record_flight(args.seconds)
        counts = {name: sum(1 for n, _ in calls if n == name) for name in CALLS}
        print(f"recorded {len(calls)} calls of a {args.seconds + 2.6:.0f} s flight in {time.perf_counter() - start:.1f} s: "
              + ", ".join(f"{n} {c}" for n, c in counts.items()))

        names = list(variants)
        outputs = {}
        for name in names:  # first pass: warm-up, and the outputs to compare
            returned = []
            replay(variants[name], boot_params, calls, returned)
            outputs[name] = [repr(_flat(message)) for _, message in returned]
        variants[MESSAGES_ALONE] = lambda _: rebuild_messages(returned)
        overhead_ns = _timer_overhead_ns()
        means = {name: {call: [] for call in RATES_HZ} for name in names + [MESSAGES_ALONE]}
        for r in range(args.repeats):
            rows = names + [MESSAGES_ALONE]
            for name in rows[r % len(rows):] + rows[:r % len(rows)]:  # a different one first each time
                times = variants[name](None) if name == MESSAGES_ALONE else replay(variants[name], boot_params, calls)
                for call in RATES_HZ:
                    means[name][call].append(_uninterrupted_mean(times[call]) - overhead_ns)

    print(f"\nmean call [us] (timer overhead {overhead_ns:.0f} ns subtracted), median of {args.repeats} repeats, "
          "alternating; cost = sum of call x rate")
    header = "".join(f"{call.removeprefix('update_'):>17s}" for call in RATES_HZ)
    print(f"{'variant':24s}{header}   {'us CPU per sim-s':>17s} {'(range)':>15s}  outputs")
    totals, repeat_sums = {}, {}
    first = names[0]
    for name in names:
        per_call = {call: statistics.median(means[name][call]) / 1000.0 for call in RATES_HZ}
        sums = [sum(means[name][call][r] / 1000.0 * hz for call, hz in RATES_HZ.items()) for r in range(args.repeats)]
        totals[name], repeat_sums[name] = statistics.median(sums), sums
        same = "the reference" if name == first else (
            "identical" if outputs[name] == outputs[first] else
            f"DIFFER from call {next(i for i, (a, b) in enumerate(zip(outputs[name], outputs[first])) if a != b)}")
        cells = "".join(f"{per_call[call]:17.2f}" for call in RATES_HZ)
        print(f"{name:24s}{cells}   {totals[name]:17.0f} {f'{min(sums):.0f}-{max(sums):.0f}':>15s}  {same}")
    per_call = {call: statistics.median(means[MESSAGES_ALONE][call]) / 1000.0 for call in RATES_HZ}
    sums = [sum(means[MESSAGES_ALONE][call][r] / 1000.0 * hz for call, hz in RATES_HZ.items()) for r in range(args.repeats)]
    cells = "".join(f"{per_call[call]:17.2f}" for call in RATES_HZ)
    print(f"{MESSAGES_ALONE:24s}{cells}   {statistics.median(sums):17.0f} {f'{min(sums):.0f}-{max(sums):.0f}':>15s}  "
          "(building the returned messages again, alone)")
    for name in names[1:]:
        paired = statistics.median(a / b for a, b in zip(repeat_sums[first], repeat_sums[name]))
        print(f"{name}: {totals[first] / totals[name]:.2f}x less CPU per simulated second than {first} "
              f"(median of the repeats' own ratios: {paired:.2f}x)")
    print(f"load average at end: {_loadavg()}")


if __name__ == "__main__":
    main()
