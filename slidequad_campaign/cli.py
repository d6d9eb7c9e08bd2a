"""`slidequad-campaign`: hundreds of seeded runs from one campaign file, and their statistics.

    slidequad-campaign examples/campaigns/figure_eight_200_seeds.toml          # every local core
    slidequad-campaign SPEC.toml --workers 1 --out results/f8                  # serially, elsewhere
    slidequad-campaign SPEC.toml --ray local --workers 2                       # a local Ray instance
    slidequad-campaign SPEC.toml --ray ray://head:10001                        # a Ray cluster
    slidequad-campaign SPEC.toml --list                                        # the runs, not flown
    slidequad-campaign report campaign-results/figure_eight_200_seeds          # tables and plots

Results go to `campaign-results/<file name>/` unless --out says otherwise: the journal
(runs.jsonl), results.parquet and results.csv. Running the same file again resumes: finished runs
(failed ones included, unless --retry-failed) are not flown again. Exit status: 0 every run ok,
1 some run failed, 2 bad input, 130 interrupted by Ctrl-C or SIGTERM (run it again to resume).
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import sys
import time
from pathlib import Path

from slidequad_campaign.journal import Journal
from slidequad_campaign.runner import FAILED
from slidequad_campaign.spec import Campaign, CampaignError, load_campaign
from slidequad_campaign.table import write_results


def run_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="slidequad-campaign", description=__doc__.split("\n\n")[0],
                                     epilog="slidequad-campaign report RESULTS --help: the report's options")
    parser.add_argument("spec", type=Path, help="the campaign file (TOML; docs/campaigns.md)")
    parser.add_argument("--out", type=Path, metavar="DIR", help="results directory (default campaign-results/<name>)")
    parser.add_argument("--workers", type=int, metavar="N",
                        help="processes (default: one per core); with --ray local, the Ray instance's CPUs")
    parser.add_argument("--ray", metavar="ADDRESS",
                        help="run on the Ray cluster at ADDRESS, or on a local Ray instance: --ray local")
    parser.add_argument("--retry-failed", action="store_true", help="fly the runs that failed last time again")
    parser.add_argument("--list", action="store_true", help="print each run's command and stop")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (there is none when stderr is no terminal)")
    return parser


def report_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="slidequad-campaign report",
                                     description="Per-cell statistics, paired comparisons of the modes, plots.")
    parser.add_argument("results", type=Path, help="a results directory, or its results.parquet / .csv")
    parser.add_argument("--out", type=Path, metavar="DIR", help="where the report goes (default RESULTS/report)")
    parser.add_argument("--baseline", default="conventional", choices=("conventional", "arm_only", "combined"),
                        help="the mode every other mode is compared with, seed by seed")
    parser.add_argument("--x", metavar="COLUMN", help="the swept column on the figures' x axis, e.g. param.SIM_ARM_WN "
                                                      "(default: the first swept column)")
    return parser


def _todo(campaign: Campaign, finished: dict[str, dict], retry_failed: bool) -> list:
    return [run for run in campaign.runs if run.run_id not in finished
            or (retry_failed and finished[run.run_id]["status"] == FAILED)]


def _execute(args, todo: list, record) -> None:
    from slidequad_campaign import executors
    if args.ray:
        executors.run_ray(todo, args.ray, args.workers, record)
        return
    workers = args.workers or os.cpu_count() or 1
    if workers == 1:
        executors.run_serial(todo, record)
        return
    from firmware_sim.kernels import warm_up_all
    warm_up_all()  # compiled once here, not in every worker at once
    executors.run_processes(todo, workers, record)


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def run_campaign(args) -> int:
    try:
        campaign = load_campaign(args.spec)
    except CampaignError as exc:
        print(f"slidequad-campaign: {exc}", file=sys.stderr)
        return 2
    if args.workers is not None and args.workers < 1:
        print("slidequad-campaign: --workers must be at least 1", file=sys.stderr)
        return 2
    if args.list:
        for run in campaign.runs:
            print(run.run_id, run.scenario, run.mode, f"seed={run.seed}",
                  " ".join(f"{k}={v}" for k, v in (*run.params, *run.options, *run.fault_params)))
        print(f"{len(campaign.runs)} runs", file=sys.stderr)
        return 0
    out_dir = args.out or Path("campaign-results") / args.spec.stem
    out_dir.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(args.spec, out_dir / "campaign.toml")
    journal = Journal(out_dir / "runs.jsonl")
    finished = journal.rows()
    todo = _todo(campaign, finished, args.retry_failed)
    done_before = len(campaign.runs) - len(todo)
    print(f"campaign {campaign.name!r}: {len(campaign.runs)} runs, {done_before} already done"
          + (f" ({journal.torn_lines} torn journal line(s) skipped)" if journal.torn_lines else "")
          + f", {len(todo)} to fly -> {out_dir}", file=sys.stderr)
    from tqdm import tqdm
    bar = tqdm(total=len(todo), unit="run", dynamic_ncols=True, file=sys.stderr,
               disable=True if args.no_progress else None)  # None: off when stderr is no terminal
    flown = failed = 0

    def record(row: dict) -> None:
        nonlocal flown, failed
        journal.append(row)
        finished[row["run_id"]] = row
        flown += 1
        failed += row["status"] == FAILED
        bar.set_postfix(failed=failed, refresh=False)
        bar.update(1)

    signal.signal(signal.SIGTERM, _interrupt)  # a cancelled CI job stops the campaign as Ctrl-C does
    started = time.monotonic()
    interrupted = False
    try:
        if todo:
            _execute(args, todo, record)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    rows = [finished[run.run_id] for run in campaign.runs if run.run_id in finished]
    if rows:
        parquet, csv = write_results(rows, out_dir)
    all_failed = sum(row["status"] == FAILED for row in rows)
    print(f"{len(rows)} of {len(campaign.runs)} runs recorded ({all_failed} failed), {flown} flown now in "
          f"{time.monotonic() - started:.0f} s" + (f"; results: {parquet}, {csv}" if rows else ""), file=sys.stderr)
    if interrupted:
        print("interrupted: run the same command again to resume", file=sys.stderr)
        return 130
    for row in rows:
        if row["status"] == FAILED:
            print(f"failed: {row['run_id']} {row['mode']} seed {row['seed']}: {row['error']}", file=sys.stderr)
    return 1 if all_failed else 0


def report(args) -> int:
    from slidequad_campaign.report import write_report
    try:
        paths = write_report(args.results, args.out, args.baseline, args.x)
    except (OSError, ValueError, KeyError) as exc:
        print(f"slidequad-campaign report: {exc}", file=sys.stderr)
        return 2
    for path in paths:
        if path.suffix == ".md":
            print(path.read_text())
    print("\n".join(f"wrote {path}" for path in paths), file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["report"]:
        return report(report_parser().parse_args(argv[1:]))
    return run_campaign(run_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
