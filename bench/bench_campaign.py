"""Campaign throughput: runs per minute serially, on every local core, and on a local Ray instance
with two workers; and whether every run's metrics are identical across the three.

    python bench/bench_campaign.py [--scenario paper:figure8] [--seeds 10] [--modes conventional,arm_only,combined]

Each executor flies the same small campaign (the scenario in each mode on seeds 1..N, from a
fresh results directory) through `slidequad-campaign` as a user runs it, in a process of its
own: the wall time includes starting the workers (and the Ray instance), as a user waits for
them. Runs per minute = runs / wall time. The runs are lockstep and seeded, so their metrics do
not depend on the executor or the load: the script compares every metric of every run with the
serial ones and says how many differ (0 expected). Prints the load average at the start and end.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

EXECUTORS = (("serial", ["--workers", "1"]),
             (f"local processes ({os.cpu_count()} cores)", []),
             ("local Ray, 2 workers", ["--ray", "local", "--workers", "2"]))


def _loadavg() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _campaign(directory: Path, scenario: str, modes: list[str], seeds: int) -> Path:
    spec = directory / "bench.toml"
    spec.write_text(f'name = "bench"\nscenario = "{scenario}"\nmodes = {modes!r}\n'
                    f"seeds = {{ first = 1, count = {seeds} }}\n".replace("'", '"'))
    return spec


def _fly(spec: Path, out: Path, extra: list[str]) -> float:
    started = time.perf_counter()
    subprocess.run([sys.executable, "-m", "slidequad_campaign.cli", str(spec), "--out", str(out),
                    "--no-progress", *extra], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                   text=True)
    return time.perf_counter() - started


def _metrics(out: Path) -> pd.DataFrame:
    frame = pd.read_parquet(out / "results.parquet")
    if (frame["status"] != "ok").any():
        raise SystemExit(f"a run failed in {out}: {frame.loc[frame['status'] != 'ok', 'error'].iloc[0]}")
    return frame.set_index("run_id").sort_index()[[c for c in frame.columns if c.startswith("m.")]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="paper:figure8", choices=("paper:figure8", "paper:waypoints"))
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--modes", default="conventional,arm_only,combined")
    args = parser.parse_args()
    modes = args.modes.split(",")
    print(f"load average at start: {_loadavg()}")
    with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp:
        spec = _campaign(Path(tmp), args.scenario, modes, args.seeds)
        runs = len(modes) * args.seeds
        print(f"{runs} runs of {args.scenario} ({', '.join(modes)}; seeds 1-{args.seeds})")
        print(f"{'executor':32s} {'wall [s]':>9s} {'runs/min':>9s} {'x serial':>9s} {'metrics differing':>18s}")
        reference, serial_wall = None, None
        for index, (name, extra) in enumerate(EXECUTORS):
            out = Path(tmp) / f"executor-{index}"  # each from an empty results directory
            wall = _fly(spec, out, extra)
            metrics = _metrics(out)
            if reference is None:
                reference, serial_wall = metrics, wall
            differing = int((metrics.ne(reference) & ~(metrics.isna() & reference.isna())).to_numpy().sum())
            print(f"{name:32s} {wall:9.1f} {60 * runs / wall:9.1f} {serial_wall / wall:9.2f} "
                  f"{differing:>8d} of {metrics.size}")
    print(f"load average at end: {_loadavg()}")


if __name__ == "__main__":
    main()
