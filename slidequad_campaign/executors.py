"""Where a campaign's runs execute: in this process, on every local core, or on a Ray cluster.

Each executor calls `runner.execute` once per run and hands every row to `record` as soon as it
is done, in completion order. None of them schedules anything itself beyond keeping a bounded
window of runs submitted: the local one is the standard library's process pool, the cluster one
is Ray's scheduler, and the same runs give the same rows on either (the flights are lockstep and
seeded; only `wall_s` and `host` differ).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import socket
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from slidequad_campaign.runner import FAILED, execute
from slidequad_campaign.spec import Run

Record = Callable[[dict], None]
WORKER_DIED = ("the worker process died during this run (killed, out of memory, or a crash in native "
               "code); flown alone again, it died again")


def failed_row(run: Run, error: str) -> dict:
    row = run.describe()
    row.update(status=FAILED, error=error, command=None)
    return row


def run_serial(runs: Iterable[Run], record: Record) -> None:
    for run in runs:
        record(execute(run))


def _ignore_interrupts() -> None:
    """Workers leave Ctrl-C to the campaign, which lets the runs in flight finish and be recorded."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _pool(workers: int) -> ProcessPoolExecutor:
    # spawn, not fork: the campaign process may hold threads (the progress bar's) and Ray or numba state
    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_ignore_interrupts)


def _drain(pool: ProcessPoolExecutor, runs: list[Run], workers: int, record: Record) -> tuple[list[Run], list[Run]]:
    """Run `runs` with at most `workers` in flight. When the pool breaks (a worker died): (the runs
    that were in flight, one of which killed it; those never started). ([], []) when all ran."""
    queue = list(reversed(runs))
    in_flight = {}
    try:
        while queue or in_flight:
            while queue and len(in_flight) < workers:
                in_flight[pool.submit(execute, queue[-1])] = queue[-1]  # a broken pool refuses: the run stays queued
                queue.pop()
            done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
            for future in done:
                row = future.result()  # raises BrokenProcessPool with the run still counted in flight
                del in_flight[future]
                record(row)
    except BrokenProcessPool:
        return list(in_flight.values()), list(reversed(queue))
    except KeyboardInterrupt:
        for future in in_flight:  # let the runs in flight finish and be recorded; start no more
            try:
                record(future.result())
            except BrokenProcessPool:
                pass
        raise
    return [], []


def run_processes(runs: Iterable[Run], workers: int, record: Record) -> None:
    """On `workers` local processes. A run whose worker dies is flown again alone in a fresh
    worker, so that the innocent runs that shared the broken pool lose nothing; if it kills that
    one too, it is recorded as failed and the campaign goes on."""
    pending = list(runs)
    while pending:
        with _pool(workers) as pool:
            suspects, pending = _drain(pool, pending, workers, record)
        for suspect in suspects:
            with _pool(1) as alone:
                if _drain(alone, [suspect], 1, record)[0]:
                    record(failed_row(suspect, WORKER_DIED))


RAY_CONNECT_TIMEOUT_S = 5.0


def _check_reachable(address: str) -> None:
    """Refuse at once a HOST:PORT nothing listens on (Ray itself would retry for minutes)."""
    host, sep, port = address.rpartition(":")
    if not sep or "://" in address or not port.isdigit():
        return  # "auto", or a form Ray resolves itself
    try:
        socket.create_connection((host, int(port)), timeout=RAY_CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise SystemExit(f"slidequad-campaign: no Ray cluster answers at {address} ({exc.strerror or exc}); start "
                         "one with `ray start --head`, or use --ray local") from None


def run_ray(runs: Iterable[Run], address: str, workers: int | None, record: Record) -> None:
    """On a Ray cluster (`address`), or a Ray instance of `workers` CPUs started here ("local").
    Every node needs slidequad installed in the same version (docs/campaigns.md)."""
    try:
        import ray
        from ray.exceptions import RayError
    except ImportError:
        raise SystemExit("slidequad-campaign: --ray needs Ray: pip install -e '.[ray]' in the slidequad checkout") from None
    local = address == "local"
    if local:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # a local instance reports to nobody
    else:
        _check_reachable(address)
    # "local": always a new instance, on loopback (nothing outside this machine needs to reach it)
    where = {"num_cpus": workers, "_node_ip_address": "127.0.0.1"} if local else {}
    ray.init(address=address, include_dashboard=False, log_to_driver=False, logging_level="ERROR",
             configure_logging=False, **where)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(execute)
        window = 2 * max(1, int(ray.cluster_resources().get("CPU", 1)))
        queue = list(reversed(list(runs)))
        in_flight = {}
        while queue or in_flight:
            while queue and len(in_flight) < window:
                run = queue.pop()
                in_flight[remote.remote(run)] = run
            done, _ = ray.wait(list(in_flight), num_returns=1)
            for ref in done:
                run = in_flight.pop(ref)
                try:
                    record(ray.get(ref))
                except RayError as exc:
                    record(failed_row(run, f"Ray: {type(exc).__name__}: {exc}".splitlines()[0]))
    finally:
        ray.shutdown()
