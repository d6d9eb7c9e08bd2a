"""`slidequad-sitl --count N`: N vehicles, each its own `slidequad-sitl` process, under one supervisor.

A process per vehicle, as PX4's multi-vehicle SITL runs one px4 per instance: each has its own
interpreter (its own GIL, so N vehicles use N cores) and fails alone. The supervisor imports the
flight stack and loads its compiled kernels once, then forks the vehicles from itself
(`firmware_sim.forked_process`): they start at once and share the interpreter's and libraries'
memory pages instead of each loading its own. Vehicle k (0-based) is
instance base+k (base = --instance), system id base+k+1, and with PX4's port layout sends from
18570+i to 14550, so one GCS on udpin:0.0.0.0:14550 sees them all. Per vehicle the supervisor
also shifts: --listen/--tcp ports (+k), --seed (+k), home (k x --spacing metres east, so they do
not start in one spot), --state-dir and --log-dir (an instance-<i> subdirectory each). --gcs and --api stay:
one GCS hears every vehicle on one port. Everything else is passed through unchanged.

Children's output lines are prefixed `[sysid N] `. SIGINT, SIGTERM (and SIGHUP, as SIGTERM) are
forwarded; the children run in their own sessions, so a terminal's Ctrl-C reaches them once, through
the supervisor. It exits when all have, with the worst exit status; a vehicle that exits on its own
is reported at once, the others keep flying. With --json-summary it prints one JSON list of every
vehicle's summary (plus its instance, system_id and exit_status).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Callable, TextIO

from firmware_sim.compile_notice import CompileNotice
from firmware_sim.forked_process import ForkedProcess
from firmware_sim.runtime.pacing import LOCKSTEP
from slidequad_fc.geodesy import LocalProjection

MAX_INSTANCE = 254  # system id = instance + 1 <= 255
POLL_INTERVAL_S = 0.1
STOP_TIMEOUT_S = 15.0   # after a forwarded signal, children still running then are killed
READER_JOIN_S = 5.0
FORWARDED = {signal.SIGINT: signal.SIGINT, signal.SIGTERM: signal.SIGTERM, signal.SIGHUP: signal.SIGTERM}

# every option of sitl_cli's parser, by dest: how child_argv passes it on (a new option must be added here)
PER_VEHICLE = {"instance", "seed", "home", "listen", "tcp", "state_dir", "log_dir"}
PASSED_THROUGH = {"lockstep", "free_running", "speedup", "duration", "stats_after", "param", "profile", "gcs", "api",
                  "no_default_links", "no_mavlink", "wipe", "no_log", "log_rate", "status_interval", "json_summary",
                  "link_loss", "link_delay_ms", "link_jitter_ms", "link_dup", "link_reorder",
                  "signing_key", "signing_unsigned", "no_signing_setup"}
SUPERVISOR_ONLY = {"count", "spacing"}
NEVER_WITH_COUNT = {"stepped"}  # sitl_cli refuses these with --count before a swarm starts: always unset here


class SwarmError(ValueError):
    """The options cannot give every vehicle what it needs; the message says which."""


def check(args: argparse.Namespace) -> None:
    """Refuse what would fail in a child only after the others have started."""
    unknown = set(vars(args)) - PER_VEHICLE - PASSED_THROUGH - SUPERVISOR_ONLY - NEVER_WITH_COUNT
    if unknown:
        raise SwarmError(f"--count cannot pass {', '.join(sorted(unknown))} to the vehicles yet (firmware_sim/swarm.py)")
    last = args.instance + args.count - 1
    if last > MAX_INSTANCE:
        raise SwarmError(f"--instance {args.instance} with --count {args.count} needs instances up to {last}; "
                         f"the last system id would exceed 255")
    for host, port in args.listen:
        if port + args.count - 1 > 65535:
            raise SwarmError(f"--listen {host}:{port} with --count {args.count} runs past UDP port 65535")
    for port in args.tcp:
        if port + args.count - 1 > 65535:
            raise SwarmError(f"--tcp {port} with --count {args.count} runs past TCP port 65535")
    if not (math.isfinite(args.spacing) and args.spacing >= 0.0):
        raise SwarmError(f"--spacing {args.spacing} must be 0 or more metres")


def child_argv(args: argparse.Namespace, k: int) -> list[str]:
    """The command line of vehicle k (0-based): `args` with the per-vehicle shifts applied."""
    instance = args.instance + k
    home = LocalProjection(args.home).to_geodetic(0.0, k * args.spacing, 0.0)
    argv = ["--instance", str(instance), "--seed", str(args.seed + k),
            f"--home={home.lat_deg!r},{home.lon_deg!r},{home.alt_m!r}", "--profile", args.profile,
            "--log-rate", str(args.log_rate), "--status-interval", repr(args.status_interval),
            "--stats-after", repr(args.stats_after), "--signing-unsigned", args.signing_unsigned]
    if args.speedup is not None:
        argv += ["--speedup", repr(args.speedup)]
    if args.duration:
        argv += ["--duration", repr(args.duration)]
    for name, value in args.param:
        argv += ["--param", f"{name}={value!r}"]
    for host, port in args.gcs:
        argv += ["--gcs", f"{host}:{port}"]
    for host, port in args.api:
        argv += ["--api", f"{host}:{port}"]
    for host, port in args.listen:
        argv += ["--listen", f"{host}:{port + k}"]
    for port in args.tcp:
        argv += ["--tcp", str(port + k)]
    if args.state_dir is not None:
        argv += ["--state-dir", str(Path(args.state_dir) / f"instance-{instance}")]
    if args.log_dir is not None:
        argv += ["--log-dir", str(Path(args.log_dir) / f"instance-{instance}")]
    for dest in ("link_loss", "link_delay_ms", "link_jitter_ms", "link_dup", "link_reorder"):
        up, down = getattr(args, dest)
        if up or down:
            argv += ["--" + dest.replace("_", "-"), f"up={up!r},down={down!r}"]
    if args.signing_key is not None:
        argv += ["--signing-key", args.signing_key.hex()]
    for flag in ("lockstep", "free_running", "no_default_links", "no_mavlink", "wipe", "no_log", "json_summary",
                 "no_signing_setup"):
        if getattr(args, flag):
            argv.append("--" + flag.replace("_", "-"))
    return argv


def warm_up() -> None:
    """Import the flight stack and load (or compile) its kernels here, once, before forking."""
    from firmware_sim.sitl import Sitl, SitlConfig
    Sitl(SitlConfig(timing=LOCKSTEP), CompileNotice()).close()
    gc.collect()
    gc.freeze()  # the children's collections then leave the shared objects (and their pages) alone


class _Vehicle:
    """One forked child process and the threads copying its output, line by line, prefixed."""

    def __init__(self, args: argparse.Namespace, k: int, lock: threading.Lock, vehicle_main: Callable[[list], int]):
        self.instance = args.instance + k
        self.system_id = self.instance + 1
        self.summary: dict | None = None
        self.reported = False
        self._json = args.json_summary
        self._lock = lock
        argv = child_argv(args, k)
        self.proc = ForkedProcess(lambda: vehicle_main(argv), reset_signals=tuple(FORWARDED))
        self._readers = [threading.Thread(target=self._copy, args=(self.proc.stdout, sys.stdout, True), daemon=True),
                         threading.Thread(target=self._copy, args=(self.proc.stderr, sys.stderr, False), daemon=True)]

    def start_copying(self) -> None:
        """After every fork (see `firmware_sim.forked_process`)."""
        for reader in self._readers:
            reader.start()

    def _copy(self, source: TextIO, sink: TextIO, is_stdout: bool) -> None:
        prefix = f"[sysid {self.system_id}] "
        for line in source:
            if is_stdout and self._json and line.startswith("{"):
                try:
                    self.summary = json.loads(line)
                    continue
                except ValueError:
                    pass  # not the summary: shown like any other line
            with self._lock:
                try:
                    sink.write(prefix + line if line.endswith("\n") else prefix + line + "\n")
                    sink.flush()
                except OSError:
                    pass  # our output is gone (a closed pipe): keep draining, or the vehicle blocks on print

    @property
    def exit_status(self) -> int | None:
        """The process's status as a shell shows it (128 + N when killed by signal N), None if running."""
        code = self.proc.poll()
        return None if code is None else (code if code >= 0 else 128 - code)

    def signal(self, signum: int) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signum)

    def close(self) -> None:
        """After the process has exited: the rest of its output, then its pipes."""
        for reader in self._readers:
            if reader.ident is not None:  # started
                reader.join(timeout=READER_JOIN_S)
        self.proc.stdout.close()
        self.proc.stderr.close()


class Swarm:
    """Starts the vehicles, forwards signals, waits for all of them (see the module notes)."""

    def __init__(self, args: argparse.Namespace, vehicle_main: Callable[[list], int]):
        check(args)
        self.args = args
        self._vehicle_main = vehicle_main
        self.vehicles: list[_Vehicle] = []
        self._lock = threading.Lock()
        self._stop_requested_at: float | None = None
        self._killed = False

    def _say(self, text: str, stream: TextIO = sys.stdout) -> None:
        with self._lock:
            print(f"slidequad-sitl: {text}", file=stream, flush=True)

    def _forward(self, signum: int, _frame) -> None:
        if self._stop_requested_at is None:
            self._stop_requested_at = time.monotonic()
        for vehicle in self.vehicles:
            vehicle.signal(FORWARDED[signum])

    def run(self) -> int:
        args = self.args
        previous = {signum: signal.signal(signum, self._forward) for signum in FORWARDED}
        failed = 0
        try:
            self._say(f"{args.count} vehicles, system ids {args.instance + 1}..{args.instance + args.count}, "
                      f"{args.spacing:g} m apart eastwards")
            warm_up()
            for k in range(args.count):
                if self._stop_requested_at is not None:
                    break
                try:
                    vehicle = _Vehicle(args, k, self._lock, self._vehicle_main)
                except OSError as exc:  # no process to start: stop the ones that did start
                    self._say(f"cannot start vehicle {k + 1} of {args.count}: {exc}", sys.stderr)
                    self._forward(signal.SIGTERM, None)
                    failed = 2
                    break
                self.vehicles.append(vehicle)
                self._say(f"vehicle sysid {vehicle.system_id}: pid {vehicle.proc.pid}")
            for vehicle in self.vehicles:
                vehicle.start_copying()
            self._wait()
        finally:
            for vehicle in self.vehicles:  # only after an error of our own: no vehicle outlives us
                if vehicle.proc.poll() is None:
                    vehicle.proc.kill()
                    vehicle.proc.wait()
            for vehicle in self.vehicles:
                vehicle.close()
            for signum, handler in previous.items():
                signal.signal(signum, handler)
        if args.json_summary:
            print(json.dumps([{"instance": v.instance, "system_id": v.system_id, "exit_status": v.exit_status,
                               **(v.summary or {})} for v in self.vehicles]), flush=True)
        return max([failed] + [v.exit_status for v in self.vehicles])

    def _wait(self) -> None:
        while True:
            running = 0
            for vehicle in self.vehicles:
                status = vehicle.exit_status
                if status is None:
                    running += 1
                elif not vehicle.reported:
                    vehicle.reported = True
                    self._report_exit(vehicle, status)
            if not running:
                return
            if (not self._killed and self._stop_requested_at is not None
                    and time.monotonic() - self._stop_requested_at > STOP_TIMEOUT_S):
                self._killed = True
                for vehicle in self.vehicles:
                    if vehicle.proc.poll() is None:
                        self._say(f"vehicle sysid {vehicle.system_id} did not stop within {STOP_TIMEOUT_S:g} s: "
                                  "killed", sys.stderr)
                        vehicle.proc.kill()
            time.sleep(POLL_INTERVAL_S)

    def _report_exit(self, vehicle: _Vehicle, status: int) -> None:
        """Say so when a vehicle ends on its own (not at its --duration, not stopped by us)."""
        expected = self._stop_requested_at is not None or (self.args.duration and status == 0)
        if not expected:
            others = sum(v.proc.poll() is None for v in self.vehicles)
            self._say(f"vehicle sysid {vehicle.system_id} exited with status {status}; "
                      f"{others} other{'s' if others != 1 else ''} still running", sys.stderr)


def run(args: argparse.Namespace, vehicle_main: Callable[[list], int]) -> int:
    """Run `args.count` vehicles, each child calling `vehicle_main` (the single-vehicle CLI) with its argv."""
    try:
        swarm = Swarm(args, vehicle_main)
    except SwarmError as exc:
        print(f"slidequad-sitl: {exc}", file=sys.stderr)
        return 2
    return swarm.run()
