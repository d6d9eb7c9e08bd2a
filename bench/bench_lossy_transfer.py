"""Mission transfers through the emulator's bad radio: success rate and time against loss and size.

    python bench/bench_lossy_transfer.py [--quick] [--losses 0,0.05,0.1,0.2,0.3] [--sizes 10,50,150]
                                         [--runs 3] [--clients ours,mavsdk] [--jobs 2] [--seed 1]

For each client and loss rate, one `slidequad-sitl` (paced lockstep at 1x, `--listen` on a free
loopback port, `--link-loss P` both ways, `--seed S`) and one ground station on it. For each
mission size, `--runs` times: one upload and one download, each a single call of the client as a
user makes it (its own retries, no retry around it): `ours` is gcs_scripts.mission_client
(upload_mission / download_mission with their defaults: QGC's 1.5 s and 5 re-sends), `mavsdk` the
real MAVSDK C++ client (mission_raw, its 0.5 s timeout and 5 retries). A download counts as a
success only if it returns the items uploaded, field for field. When an upload fails, the mission
is put on the vehicle by further (unrecorded) uploads so that the download that follows has the
right mission to fetch.

Prints per client, loss and size: uploads and downloads that succeeded out of `--runs`, the
median wall time of the successful ones [s] (the slowest in brackets), and the failures' reasons;
/proc/loadavg before and after.

Concurrency (`--jobs`): vehicle/client pairs run side by side, each pair in its own processes.
Under loss the transfer time is set by the clients' and the vehicle's wall-clock timeouts (0.25 to
1.5 s), not by the CPU (a pair uses a few percent of a core), so a few pairs in parallel leave the
figures honest; the loss-0 rows are the exception (pure round trips): `--jobs 1` for those.
Quick (`--quick`): losses 0 and 0.2, sizes 10 and 50, 2 runs.

It reuses the e2e suite's helpers (tests/e2e: the emulator process, free ports, MAVSDK's transfers).
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

E2E = Path(__file__).resolve().parent.parent / "tests" / "e2e"
sys.path.insert(0, str(E2E))

from conftest import SitlProcess, free_port  # noqa: E402

from gcs_scripts import mission_client  # noqa: E402
from gcs_scripts.plan_files import PlanItem  # noqa: E402

OUTER_BOUND_S = 600.0  # a call that runs longer than this is a hung client, not a slow one
SETTLE_UPLOADS = 8
FIELDS = ("seq", "command", "frame", "x", "y", "z", "param1", "param2", "param3", "autocontinue")


def loadavg() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def our_items(count: int) -> list[PlanItem]:
    mavlink = mission_client.mavlink
    return [PlanItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                     (0.0, 0.5, 0.0, float("nan")), 47.397742 + 1e-5 * k, 8.545594 + 2e-5 * k, 2.0 + 0.5 * k)
            for k in range(count)]


def _timed(call, *args):
    """(ok, seconds, result or reason) of one client call."""
    started = time.monotonic()
    try:
        result = call(*args)
    except Exception as error:  # the client's own give-up, whatever it raises
        return False, time.monotonic() - started, f"{type(error).__name__}: {str(error)[:70]}"
    return True, time.monotonic() - started, result


def run_ours(port: int, sizes: list[int], runs: int) -> list[dict]:
    master = mission_client.connect(f"udpout:127.0.0.1:{port}", timeout_s=60)
    records = []
    try:
        for size in sizes:
            items = our_items(size)
            sent = [tuple(getattr(mission_client.item_message(master, seq, item), f) for f in FIELDS)
                    for seq, item in enumerate(items)]
            for _ in range(runs):
                ok, seconds, reason = _timed(mission_client.upload_mission, master, items)
                records.append(dict(size=size, direction="up", ok=ok, seconds=seconds, reason=None if ok else reason))
                for _ in range(0 if ok else SETTLE_UPLOADS):
                    if _timed(mission_client.upload_mission, master, items)[0]:
                        break
                ok, seconds, result = _timed(mission_client.download_mission, master)
                if ok and [tuple(getattr(m, f) for f in FIELDS) for m in result] != sent:
                    ok, result = False, "items differ"
                records.append(dict(size=size, direction="down", ok=ok, seconds=seconds,
                                    reason=None if ok else result))
    finally:
        master.close()
    return records


async def _mavsdk_runs(port: int, sizes: list[int], runs: int) -> list[dict]:
    import mavsdk_transfer as mt

    records = []
    async with mt.connected(f"udpout://127.0.0.1:{port}", discover_s=60) as missions:
        for size in sizes:
            items = mt.waypoints(size)
            for _ in range(runs):
                try:
                    seconds, ok, reason = await missions.upload(items, OUTER_BOUND_S), True, None
                except mt.TransferFailed as error:
                    seconds, ok, reason = float("nan"), False, str(error)
                records.append(dict(size=size, direction="up", ok=ok, seconds=seconds, reason=reason))
                for _ in range(0 if ok else SETTLE_UPLOADS):
                    try:
                        await missions.upload(items, OUTER_BOUND_S)
                        break
                    except mt.TransferFailed:
                        continue
                try:
                    seconds, got = await missions.download(OUTER_BOUND_S)
                    ok = [mt.fields(i) for i in got] == [mt.fields(i) for i in items]
                    reason = None if ok else "items differ"
                except mt.TransferFailed as error:
                    seconds, ok, reason = float("nan"), False, str(error)
                records.append(dict(size=size, direction="down", ok=ok, seconds=seconds, reason=reason))
    return records


def run_job(client: str, loss: float, sizes: list[int], runs: int, seed: int) -> list[dict]:
    """One vehicle with `--link-loss loss`, one client, every size `runs` times."""
    port = free_port()
    with tempfile.TemporaryDirectory() as state_dir:
        sitl = SitlProcess(["--no-default-links", "--listen", f"127.0.0.1:{port}", "--link-loss", str(loss),
                            "--seed", str(seed), "--no-log", "--wipe"], Path(state_dir))
        try:
            sitl.wait_until_serving()
            if client == "ours":
                records = run_ours(port, sizes, runs)
            else:
                records = asyncio.run(_mavsdk_runs(port, sizes, runs))
        finally:
            sitl.stop()
    return [dict(record, client=client, loss=loss) for record in records]


def summarise(records: list[dict], clients, losses, sizes) -> list[str]:
    lines = [f"{'client':7} {'loss':>5} {'items':>5}   {'upload ok':>9} {'median s (max)':>16}   "
             f"{'download ok':>11} {'median s (max)':>16}   failures"]
    for client in clients:
        for loss in losses:
            for size in sizes:
                cells, reasons = [], {}
                for direction in ("up", "down"):
                    runs = [r for r in records if (r["client"], r["loss"], r["size"], r["direction"])
                            == (client, loss, size, direction)]
                    good = [r["seconds"] for r in runs if r["ok"]]
                    for r in runs:
                        if not r["ok"]:
                            key = f"{direction}: {r['reason']}"
                            reasons[key] = reasons.get(key, 0) + 1
                    timing = f"{statistics.median(good):.2f} ({max(good):.2f})" if good else "-"
                    width = 9 if direction == "up" else 11
                    cells.append(f"{f'{len(good)}/{len(runs)}':>{width}} {timing:>16}")
                why = "; ".join(f"{n}x {reason}" for reason, n in reasons.items())
                lines.append(f"{client:7} {loss:>5g} {size:>5}   {cells[0]}   {cells[1]}   {why}")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--losses", default="0,0.05,0.1,0.2,0.3")
    parser.add_argument("--sizes", default="10,50,150")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--clients", default="ours,mavsdk")
    parser.add_argument("--jobs", type=int, default=2, help="vehicle/client pairs at once")
    parser.add_argument("--seed", type=int, default=1, help="the first vehicle's --seed (then +1 per pair)")
    parser.add_argument("--quick", action="store_true", help="losses 0,0.2, sizes 10,50, 2 runs")
    args = parser.parse_args()
    if args.quick:
        args.losses, args.sizes, args.runs = "0,0.2", "10,50", 2
    losses = [float(v) for v in args.losses.split(",")]
    sizes = [int(v) for v in args.sizes.split(",")]
    clients = args.clients.split(",")
    jobs = [(client, loss) for loss in sorted(losses, reverse=True) for client in clients]  # slowest first
    print(f"bench_lossy_transfer: clients {clients}, loss {losses} both ways, sizes {sizes}, {args.runs} runs, "
          f"{args.jobs} pairs at once; loadavg before {loadavg()}", flush=True)
    started = time.monotonic()
    records: list[dict] = []
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(run_job, client, loss, sizes, args.runs, args.seed + index)
                   for index, (client, loss) in enumerate(jobs)]
        for future in futures:
            records.extend(future.result())
    print("\n".join(summarise(records, clients, losses, sizes)))
    print(f"{time.monotonic() - started:.0f} s wall; loadavg after {loadavg()}")


if __name__ == "__main__":
    main()
