"""How soon a ground station is heard again after a flood sent from its own address, while hovering at 1x.

    python bench/bench_flood_recovery.py [--datagrams 100000] [--rate 4000] [--rounds 3] [--seed 1]

An in-process vehicle (paced lockstep at 1x, one listen link, no logs) hovers 2 m up. Another
process is the ground station: one UDP socket, beating once a second, and from that same socket
(same address, so the flood lands in the ground station's own backlog and parser)
`--datagrams` hostile datagrams (gcs_scripts/fuzz.py, every kind mixed) at `--rate` per second.
When the last one is out it sends a PING every 10 ms; the recovery time is the wall time from
the flood's end to the first PING answer (the vehicle answers a PING as soon as it parses it, so
this is the time the backlog left by the flood takes to drain). Printed per round: the recovery
time, the vehicle's receive counts, and control releases skipped; then the median, and the load
average before and after.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import socket
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

PING_INTERVAL_S = 0.01
GIVE_UP_S = 30.0
CONTROL_TASKS = ("sensors_imu", "estimator", "position_control", "attitude_control", "arm_control",
                 "actuator_output")


def _ground_station(port: int, count: int, rate: float, seed: int, start, result) -> None:
    """Another process: the GCS and the flood on one socket; puts (recovery s, sent) on `result`."""
    os.environ["MAVLINK20"] = "1"
    from pymavlink.dialects.v20 import common as mavlink

    from gcs_scripts.fuzz import HostileTraffic

    class Sink:
        def write(self, data):
            pass

    mav = mavlink.MAVLink(Sink(), 255, 190)
    mav.robust_parsing = True
    stream = HostileTraffic(seed).stream()
    datagrams = [next(stream).datagram for _ in range(count)]
    vehicle = ("127.0.0.1", port)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.setblocking(False)
        heartbeat = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)

        def send(data: bytes) -> None:
            try:
                sock.sendto(data, vehicle)
            except OSError:
                pass  # a full send buffer: lost, as a radio's would be

        def drain() -> list:
            received = []
            while True:
                try:
                    data = sock.recv(65535)
                except (BlockingIOError, InterruptedError):
                    return received
                received.extend(m for m in (mav.parse_buffer(data) or ()) if m.get_type() != "BAD_DATA")

        send(heartbeat.pack(mav))
        start.wait(600)
        began = next_beat = time.perf_counter()
        for index, datagram in enumerate(datagrams):
            now = time.perf_counter()
            if now >= next_beat:
                send(heartbeat.pack(mav))
                next_beat = now + 1.0
                drain()
            if (ahead := began + index / rate - time.perf_counter()) > 0:
                time.sleep(ahead)
            send(datagram)
        ended = time.perf_counter()
        drain()
        seq, next_ping, recovered = 0, ended, None
        while recovered is None and time.perf_counter() - ended < GIVE_UP_S:
            now = time.perf_counter()
            if now >= next_ping:
                send(mavlink.MAVLink_ping_message(int(now * 1e6), seq, 0, 0).pack(mav))
                seq, next_ping = seq + 1, now + PING_INTERVAL_S
            for msg in drain():
                if msg.get_type() == "PING" and msg.target_system == 255:
                    recovered = time.perf_counter() - ended
            time.sleep(0.001)
    result.put((recovered, count))


def round_(datagrams: int, rate: float, seed: int) -> dict:
    from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig
    from slidequad_fc.messages import TrajectorySetpoint

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    context = multiprocessing.get_context("spawn")
    start, result = context.Event(), context.Queue()
    gcs = context.Process(target=_ground_station, args=(port, datagrams, rate, seed, start, result))
    gcs.start()
    config = SitlConfig(timing="paced", seed=seed, link=LinkConfig(default_links=False, listen=(("127.0.0.1", port),)))
    try:
        with Sitl(config) as sitl:
            sitl.run_for(3.0)
            hold = sitl.firmware.bus.latest("vehicle_state").position_ned_m
            target = (hold[0], hold[1], hold[2] - 2.0)
            sitl.firmware.setpoint_source = lambda now, state: TrajectorySetpoint(now, target)
            sitl.firmware.arm(sitl.now_us())
            sitl.run_for(3.0)
            sitl.reset_stats()
            start.set()
            while result.empty():
                sitl.run_for(0.2)
            recovered, sent = result.get()
            summary = sitl.summary()
    finally:
        gcs.join(30)
    return {"recovered_s": recovered, "sent": sent, "rx": next(iter(summary["link_rx"].values())),
            "skipped_control": sum(t["skipped"] for t in summary["tasks"] if t["task"] in CONTROL_TASKS)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--datagrams", type=int, default=100_000)
    parser.add_argument("--rate", type=float, default=4000.0, help="hostile datagrams per wall second")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; {args.datagrams} hostile "
          f"datagrams at {args.rate:g}/s from the GCS's own address, hovering at 1x", flush=True)
    times = []
    for n in range(args.rounds):
        r = round_(args.datagrams, args.rate, args.seed + n)
        rx = r["rx"]
        shown = "never (gave up)" if r["recovered_s"] is None else f"{r['recovered_s']:.3f} s"
        print(f"round {n + 1}: heard again after {shown}; vehicle read {rx['datagrams']} datagrams, "
              f"{rx['messages']} messages, {rx['bad_data']} bad, dropped {rx['backlog_dropped']} (backlog) + "
              f"{rx['kernel_dropped']} (kernel); {rx['deferred_ticks']} ticks over budget; control releases "
              f"skipped {r['skipped_control']}", flush=True)
        times.append(r["recovered_s"] if r["recovered_s"] is not None else float("inf"))
    print(f"median recovery {statistics.median(times):.3f} s over {len(times)} rounds")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
