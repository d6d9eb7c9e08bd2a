"""Where one vehicle's CPU goes: per task (the scheduler's own execution times) and per function
(cProfile), hovering at the command line's defaults (px4 profile, its default links, logs on).

    python bench/bench_profile.py [--timing paced|lockstep] [--seconds 10] [--top 25] [--no-profile]

The vehicle is built in process as `slidequad-sitl` builds it, on instance --instance (its ports
offset so as not to meet another vehicle on this machine), with a ground station listening on the
GCS link's remote (a UDP sink, bench/udp_sink.py, in place of 14550) and nobody on the other
links' remotes, as on a machine running only QGroundControl. After 3 s on the ground and 2 s of take-off, `--seconds` of
hovering are measured: CPU per simulated second and CPU share of the wall, every task's mean
execution time times its rate (us per simulated second), and without --no-profile the cProfile
entries with the most internal CPU time (cProfile slows Python code about twice, so read its shares,
not its absolute times). Prints the load average before and after.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import firmware_sim.sitl as sitl_module  # noqa: E402
from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig  # noqa: E402
from slidequad_fc.messages import TrajectorySetpoint  # noqa: E402
from udp_sink import telemetry_sink  # noqa: E402


def loadavg() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def measure(timing: str, seconds: float, instance: int, profile: bool, top: int, logs: bool = True) -> dict:
    with tempfile.TemporaryDirectory() as tmp, telemetry_sink() as (_, gcs_port):
        sitl_module.GCS_REMOTE_PORT = gcs_port  # the GCS link's remote (14550) is the listening sink
        config = SitlConfig(timing=timing, seed=1, link=LinkConfig(instance=instance),
                            log_dir=Path(tmp) if logs else None)
        with Sitl(config) as sitl:
            sitl.run_for(3.0)
            t0 = sitl.now_us()
            hold = sitl.firmware.bus.latest("vehicle_state").position_ned_m
            target = (hold[0], hold[1], hold[2] - 2.0)
            sitl.firmware.setpoint_source = lambda now, state: TrajectorySetpoint(now, target)
            sitl.firmware.arm(t0)
            sitl.run_for(2.0)
            sitl.reset_stats()
            profiler = cProfile.Profile(time.process_time) if profile else None  # CPU, not the sleeps
            cpu0, wall0, sim0 = time.process_time(), time.perf_counter(), sitl.now_us()
            if profiler is not None:
                profiler.enable()
            sitl.run_for(seconds)
            if profiler is not None:
                profiler.disable()
            cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
            sim_s = (sitl.now_us() - sim0) * 1e-6
            tasks = {name: stats.total_exec_ns / 1000 / sim_s for name, stats in sitl.scheduler.stats.items()}
    result = {"cpu_ms_per_sim_s": 1000 * cpu / sim_s, "cpu_percent": 100 * cpu / wall, "speed_x": sim_s / wall,
              "tasks_us_per_sim_s": tasks}
    if profiler is not None:
        out = io.StringIO()
        stats = pstats.Stats(profiler, stream=out)
        stats.sort_stats("tottime").print_stats(top)
        stats.sort_stats("cumulative").print_stats(r"telemetry.py|setpoint_targets.py|link.py|outbound.py|tlog.py", top)
        result["profile"] = out.getvalue()
    return result


def per_message(instance: int, repeats: int = 2000) -> list[tuple]:
    """Per streamed message of the default tables, hovering: sends per simulated second over every
    endpoint (whether or not anyone listens there), microseconds to build it, to pack it with
    pymavlink and with this tree's channel (`_Encoder.pack`: the encoder for the hot messages), for
    the first endpoint and again for another (the payload packed already)."""
    import timeit

    from firmware_sim.mavlink.link import _Encoder, _Sink
    from firmware_sim.mavlink.streams import DEFAULT_RATES_HZ
    from pymavlink.dialects.v20 import common as mavlink

    config = SitlConfig(timing="lockstep", seed=1, link=LinkConfig(instance=instance))
    rows = []
    with Sitl(config) as sitl:
        sitl.run_for(3.0)
        hold = sitl.firmware.bus.latest("vehicle_state").position_ned_m
        sitl.firmware.setpoint_source = lambda now, state: TrajectorySetpoint(now, (hold[0], hold[1], hold[2] - 2.0))
        sitl.firmware.arm(sitl.now_us())
        sitl.run_for(2.0)
        now_us, build = sitl.now_us(), sitl.mavlink._build
        kinds = [endpoint.name for endpoint in sitl.mavlink.link.endpoints]  # the default links: named by kind
        for msg_id in sorted({m for kind in kinds for m in DEFAULT_RATES_HZ[kind]}):
            hz = sum(DEFAULT_RATES_HZ[kind].get(msg_id, 0.0) for kind in kinds)
            message = build(msg_id, now_us)
            if not hz or message is None:
                continue
            messages = message if isinstance(message, list) else [message]
            def best_us(fn) -> float:  # the least of 5 repeats: the machine's noise only ever adds
                return min(timeit.repeat(fn, number=repeats, repeat=5)) / repeats * 1e6

            build_us = best_us(lambda: build(msg_id, now_us))
            mav = mavlink.MAVLink(_Sink(), 1, 1)
            py_us = best_us(lambda: [m.pack(mav) for m in messages])
            encoder = _Encoder(1, 1)

            def first():  # as the first endpoint packs it: the payload too
                for m in messages:
                    m.__dict__.pop("_wire_payload", None)
                    encoder.pack(m, False)

            ours_us = best_us(first)
            again_us = best_us(lambda: [encoder.pack(m, False) for m in messages])
            name = messages[0].get_type()
            rows.append((name, hz * len(messages), len(messages), build_us, py_us, ours_us, again_us))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--timing", choices=("paced", "lockstep"), default="paced")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--instance", type=int, default=37)
    parser.add_argument("--top", type=int, default=25)
    parser.add_argument("--no-profile", action="store_true")
    parser.add_argument("--no-log", action="store_true")
    parser.add_argument("--per-message", action="store_true", help="only the per-message costs")
    args = parser.parse_args()
    print(f"load average before: {loadavg()}")
    if args.per_message:
        print(f"{'message':34s} {'sent/s':>7s} {'build us':>9s} {'pymavlink pack us':>18s} {'this pack us':>13s} "
              f"{'again us':>9s}")
        for name, per_s, count, build_us, py_us, ours_us, again_us in per_message(args.instance):
            print(f"{name:34s} {per_s:7.1f} {build_us:9.1f} {py_us:18.1f} {ours_us:13.1f} {again_us:9.1f}"
                  + (f"  ({count} messages per release)" if count > 1 else ""))
        print(f"load average after: {loadavg()}")
        return
    result = measure(args.timing, args.seconds, args.instance, not args.no_profile, args.top, not args.no_log)
    print(f"{args.timing}: {result['cpu_ms_per_sim_s']:.1f} ms CPU per simulated s, {result['cpu_percent']:.1f} % "
          f"of a core, {result['speed_x']:.1f}x")
    total = sum(result["tasks_us_per_sim_s"].values())
    for name, us in sorted(result["tasks_us_per_sim_s"].items(), key=lambda kv: -kv[1]):
        print(f"  {name:20s} {us / 1000:8.2f} ms/sim s  {100 * us / total:5.1f} %")
    if "profile" in result:
        print(result["profile"])
    print(f"load average after: {loadavg()}")


if __name__ == "__main__":
    main()
