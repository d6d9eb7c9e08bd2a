"""Print the vehicle's task table from the code, with what each task reads and publishes on the bus.

    python docs/task_table.py            # the markdown table of docs/architecture.md
    python docs/task_table.py --check    # exit 1 if docs/architecture.md's copy is out of date

The rows are the tasks `firmware_sim.sitl.Sitl` hands its scheduler, as `slidequad-sitl` runs
them with logs on (the firmware's table of `firmware_sim.runtime.firmware`, the two MAVLink tasks
of `firmware_sim.mavlink`, the truth log and the pace monitor; `slidequad-sitl` adds its status
line, the paper studies their recorder), in priority order: name, rate, period, budget, priority,
straight from the `Task` objects. The bus columns are observed, not declared: the vehicle boots
in lockstep (no MAVLink socket but one send-first UDP link to the discard port, so telemetry is
built), waits for the estimator, is armed and takes off, and every `Bus.publish`, `Bus.latest`
and `Subscription.update` is recorded against the task that made it. Reads and writes outside
the bus (the HAL's truth samples and actuator latch, the commander's calls) are described in
docs/architecture.md.
"""

from __future__ import annotations

import argparse
import socket
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

from firmware_sim.runtime import bus as bus_module
from firmware_sim.runtime.firmware import BASE_RATE_HZ
from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig

DOC = Path(__file__).resolve().parent / "architecture.md"
BEGIN, END = "<!-- task-table: begin (python docs/task_table.py) -->", "<!-- task-table: end -->"
BOOT_S, FLY_S = 6.0, 4.0  # on the ground until the estimator is valid; then armed, taking off


def observed_table() -> str:
    reads: dict[str, set[str]] = {}
    writes: dict[str, set[str]] = {}
    current = [None]

    def traced(task):
        def run(now_us: int) -> None:
            current[0] = task.name
            try:
                task.run(now_us)
            finally:
                current[0] = None
        return replace(task, run=run)

    original_update = bus_module.Subscription.update

    def update(subscription):
        if current[0] is not None:
            reads.setdefault(current[0], set()).add(subscription._topic)
        return original_update(subscription)

    with tempfile.TemporaryDirectory() as logs, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
        sink.bind(("127.0.0.1", 0))  # a listener that never reads: the streams are built and sent
        config = SitlConfig(timing="lockstep", seed=1, log_dir=Path(logs),
                            link=LinkConfig(default_links=False, gcs=(sink.getsockname(),)))
        with Sitl(config) as sitl:
            bus = sitl.firmware.bus
            publish, latest = bus.publish, bus.latest

            def traced_publish(topic, message):
                if current[0] is not None:
                    writes.setdefault(current[0], set()).add(topic)
                publish(topic, message)

            def traced_latest(topic):
                if current[0] is not None:
                    reads.setdefault(current[0], set()).add(topic)
                return latest(topic)
            bus.publish, bus.latest = traced_publish, traced_latest
            # the table Sitl has built (it has no public accessor): the same Task objects, traced
            sitl._tasks[:] = [traced(task) for task in sitl._tasks]
            tasks = sorted(sitl._tasks, key=lambda t: t.priority)
            bus_module.Subscription.update = update
            try:
                sitl.run_for(BOOT_S)
                now_us = sitl.now_us()
                assert sitl.firmware.arm(now_us).accepted, "the vehicle did not arm"
                assert sitl.firmware.commander.takeoff(now_us, 2.0).accepted, "the take-off was refused"
                sitl.run_for(FLY_S)
            finally:
                bus_module.Subscription.update = original_update
    lines = [f"Base tick {BASE_RATE_HZ} Hz. Bus columns observed over {BOOT_S:g} s on the ground and "
             f"{FLY_S:g} s of take-off.", "",
             "| task | rate [Hz] | period [us] | budget [us] | priority | reads on the bus | publishes on the bus |",
             "|---|---:|---:|---:|---:|---|---|"]
    for task in tasks:
        read = ", ".join(f"`{t}`" for t in sorted(reads.get(task.name, ()))) or "-"
        wrote = ", ".join(f"`{t}`" for t in sorted(writes.get(task.name, ()))) or "-"
        lines.append(f"| `{task.name}` | {task.rate_hz} | {1_000_000 // task.rate_hz} | {task.budget_us} | "
                     f"{task.priority} | {read} | {wrote} |")
    return "\n".join(lines)


def documented_table() -> str:
    text = DOC.read_text()
    return text[text.index(BEGIN) + len(BEGIN):text.index(END)].strip()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help=f"compare with the copy in {DOC.name}")
    args = parser.parse_args()
    table = observed_table()
    if not args.check:
        print(table)
        return 0
    if table == documented_table():
        print(f"{DOC.name}: the task table is up to date")
        return 0
    print(f"{DOC.name}: the task table differs from the code's; paste this between the task-table markers:\n")
    print(table)
    return 1


if __name__ == "__main__":
    sys.exit(main())
