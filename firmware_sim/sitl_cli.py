"""`slidequad-sitl`: boot the emulated vehicle (on the ground, disarmed) and run it until stopped.

    slidequad-sitl                       # real time, MAVLink to 127.0.0.1:14550 (GCS) and :14540 (API)
    slidequad-sitl --speedup 5           # paced at 5x the wall clock (slower if the machine cannot keep up)
    slidequad-sitl --free-running        # the plant on the wall clock; late releases skipped (timing studies)
    slidequad-sitl --gcs 192.168.1.20:14550 --tcp 5760 --profile ardupilot
    slidequad-sitl --lockstep --duration 60 --seed 3 --param SQ_CTRL_MODE=1
    slidequad-sitl --count 3 --gcs 127.0.0.1:14550   # three vehicles, system ids 1-3, 3 m apart
    slidequad-sitl --signing-passphrase "correct horse"  # MAVLink 2 signing, MAVProxy's key for it
    slidequad-sitl --stepped 5555        # simulated time moves only when a test says (docs/timing.md)

Every run writes flight.tlog and truth.csv to a new directory under --log-dir (docs/flight_logs.md),
and the onboard log of each arming in the profile's format (docs/logs.md).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import signal
import sys
import time
from pathlib import Path

from firmware_sim import swarm
from firmware_sim.cli_args import param_assignment
from firmware_sim.compile_notice import CompileNotice
from firmware_sim.mavlink.impairment import ImpairmentSpec, LinkImpairment
from firmware_sim.mavlink.profiles import PROFILES
from firmware_sim.mavlink.signing import UNSIGNED_POLICIES, SigningConfig, key_from_hex, key_from_passphrase
from firmware_sim.runtime.pacing import FREE_RUNNING, LOCKSTEP, PACED, STEPPED
from firmware_sim.runtime.scheduler import Task
from firmware_sim.sitl import DEFAULT_HOME, LinkConfig, Sitl, SitlConfig
from firmware_sim.stepping.control import serve_stepped
from firmware_sim.logs.truth_log import DEFAULT_RATE_HZ, check_rate
from slidequad_fc.geodesy import GeodeticPoint
from slidequad_fc.params import ParamError

STATUS_TASK_RATE_HZ = 10
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _home(text: str) -> GeodeticPoint:
    try:
        return GeodeticPoint.parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _host_port(text: str, default_host: str | None = None) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = default_host, text
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not host or not 0 < number < 65536:
        wanted = "[HOST:]PORT" if default_host else "HOST:PORT"
        raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}")
    return host, number


def _port(text: str) -> int:
    return _host_port(text, "0.0.0.0")[1]


def default_state_dir(instance: int) -> Path:
    base = Path(os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state")
    return base / "slidequad" / f"instance-{instance}"


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive number")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not value >= 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} must be 0 or a positive number")
    return value


def _log_rate(text: str) -> int:
    try:
        rate_hz = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number of Hz") from None
    try:
        return check_rate(rate_hz)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


IMPAIRMENT_FLAGS = {"link_loss": "loss", "link_delay_ms": "delay_ms", "link_jitter_ms": "jitter_ms",
                     "link_dup": "dup", "link_reorder": "reorder"}  # dest -> ImpairmentSpec field


def _per_direction(kind: str):
    """An argparse type: `X` (both directions) or `up=X,down=Y` (either may be left out: 0), as (up, down);
    `kind` "fraction" (0..1) or "ms" (0 or more)."""
    def check(word: str, text: str) -> float:
        try:
            value = float(word)
        except ValueError:
            value = math.nan
        ok = math.isfinite(value) and value >= 0 and (kind == "ms" or value <= 1)
        if not ok:
            wanted = "a fraction from 0 to 1" if kind == "fraction" else "0 or more milliseconds"
            raise argparse.ArgumentTypeError(f"{text!r}: {word!r} is not {wanted}")
        return value

    def parse(text: str) -> tuple[float, float]:
        if "=" not in text:
            value = check(text.strip(), text)
            return value, value
        values = {"up": 0.0, "down": 0.0}
        for part in text.split(","):
            direction, sep, word = part.partition("=")
            direction = direction.strip()
            if not sep or direction not in values:
                raise argparse.ArgumentTypeError(f"{text!r}: expected X, or up=X,down=Y (up: GCS to vehicle)")
            values[direction] = check(word.strip(), text)
        return values["up"], values["down"]
    parse.__name__ = kind  # what argparse names in its error
    return parse


def impairment_of(args) -> LinkImpairment:
    """The --link-* flags as a LinkImpairment (all 0: none)."""
    up = {field: getattr(args, dest)[0] for dest, field in IMPAIRMENT_FLAGS.items()}
    down = {field: getattr(args, dest)[1] for dest, field in IMPAIRMENT_FLAGS.items()}
    return LinkImpairment(ImpairmentSpec(**up), ImpairmentSpec(**down))


def _signing_key(text: str) -> bytes:
    try:
        return key_from_hex(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _signing_passphrase(text: str) -> bytes:
    try:
        return key_from_passphrase(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _signing_key_file(text: str) -> bytes:
    try:
        return key_from_hex(Path(text).read_text(encoding="ascii"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise argparse.ArgumentTypeError(f"{text}: {exc}") from None


def signing_of(args) -> SigningConfig:
    return SigningConfig(args.signing_key, args.signing_unsigned, not args.no_signing_setup)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="slidequad-sitl", description=__doc__.split("\n\n")[0])
    timing = parser.add_argument_group("timing (default: paced lockstep at 1x; see docs/timing.md)")
    flat_or_free = timing.add_mutually_exclusive_group()
    flat_or_free.add_argument("--lockstep", action="store_true",
                              help="flat out: firmware and plant alternate with no waiting (deterministic)")
    flat_or_free.add_argument("--free-running", action="store_true",
                              help="the plant keeps wall-clock time and late releases are skipped, as on an "
                              "overloaded board (timing studies: on a loaded machine the flight changes)")
    flat_or_free.add_argument("--stepped", type=_port, nargs="?", const=0, metavar="PORT",
                              help="simulated time moves only when a test says, through a control channel on "
                              "loopback TCP PORT (default: a free one, printed); deterministic")
    timing.add_argument("--speedup", type=_positive, metavar="N",
                        help="simulated seconds per wall second (default 1); paced, a machine too slow for it "
                        "runs slower instead, and says so")
    parser.add_argument("--duration", type=_positive, metavar="S", help="simulated seconds, then exit with a summary")
    parser.add_argument("--stats-after", type=_non_negative, default=0.0, metavar="S",
                        help="leave the first S simulated seconds (boot and first calls; with --count, the other "
                        "vehicles still starting) out of the summary's loop statistics and CPU (default 0)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every simulated noise source")
    parser.add_argument("--param", metavar="NAME=VALUE", type=param_assignment, action="append", default=[],
                        help="set a parameter at boot (repeatable)")
    parser.add_argument("--home", type=_home, default=DEFAULT_HOME, metavar="LAT,LON,ALT",
                        help=f"home position (default {DEFAULT_HOME.lat_deg},{DEFAULT_HOME.lon_deg},{DEFAULT_HOME.alt_m}; "
                        "write --home=-35.3,149.1,584 for a negative latitude)")
    link = parser.add_argument_group("MAVLink (PX4 SITL layout: UDP 18570+I -> 14550, 14580+I -> 14540+I; px4 "
                                     "profile also payload 14280+I -> 14030+I, gimbal 13030+I -> 13280+I)")
    link.add_argument("--instance", type=int, default=0, metavar="I", help="port offset; system id I+1")
    link.add_argument("--profile", choices=sorted(PROFILES), default="px4", help="identity shown to the GCS")
    link.add_argument("--gcs", type=_host_port, action="append", default=[], metavar="HOST:PORT",
                      help="also send to a GCS there, e.g. on another machine (repeatable)")
    link.add_argument("--api", type=_host_port, action="append", default=[], metavar="HOST:PORT",
                      help="also send there at the API link's (onboard) rates, e.g. to a MAVSDK app on another "
                      "machine (repeatable)")
    link.add_argument("--listen", type=lambda s: _host_port(s, "0.0.0.0"), action="append", default=[],
                      metavar="[HOST:]PORT", help="wait for GCSs on this UDP port (udpin; repeatable)")
    link.add_argument("--tcp", type=_port, action="append", default=[], metavar="PORT",
                      help="accept TCP connections on this port (e.g. 5760; repeatable)")
    link.add_argument("--no-default-links", action="store_true", help="do not open the PX4-style UDP links")
    link.add_argument("--no-mavlink", action="store_true", help="run without any MAVLink link")
    bad = parser.add_argument_group(
        "bad radio (docs/bad_radio.md): impair every UDP endpoint, seeded from --seed; each value is X for both "
        "directions or up=X,down=Y (up: GCS to vehicle). TCP endpoints are never impaired (TCP is reliable)")
    bad.add_argument("--link-loss", type=_per_direction("fraction"), default=(0.0, 0.0), metavar="P",
                     help="fraction of datagrams dropped (0..1)")
    bad.add_argument("--link-delay-ms", type=_per_direction("ms"), default=(0.0, 0.0), metavar="D",
                     help="delay every datagram by D ms of wall time (plus the jitter)")
    bad.add_argument("--link-jitter-ms", type=_per_direction("ms"), default=(0.0, 0.0), metavar="J",
                     help="plus a uniform 0..J ms (may reorder datagrams)")
    bad.add_argument("--link-dup", type=_per_direction("fraction"), default=(0.0, 0.0), metavar="P",
                     help="fraction of datagrams duplicated (0..1)")
    bad.add_argument("--link-reorder", type=_per_direction("fraction"), default=(0.0, 0.0), metavar="P",
                     help="fraction of datagrams held back behind the next one (0..1)")
    signing = parser.add_argument_group(
        "MAVLink 2 signing (docs/signing.md): a key given here is stored in the state dir, as SETUP_SIGNING's is; "
        "64 zeros turn signing off")
    key = signing.add_mutually_exclusive_group()
    key.add_argument("--signing-key", type=_signing_key, metavar="HEX64", help="the 32-byte key as 64 hex digits")
    key.add_argument("--signing-passphrase", dest="signing_key", type=_signing_passphrase, metavar="TEXT",
                     help="the key MAVProxy's `signing setup TEXT` makes (SHA-256 of TEXT)")
    key.add_argument("--signing-key-file", dest="signing_key", type=_signing_key_file, metavar="FILE",
                     help="the key's 64 hex digits from FILE (kept out of the process list)")
    signing.add_argument("--signing-unsigned", choices=UNSIGNED_POLICIES, default="none",
                         help="what an unsigned (or wrongly signed) peer may do while signing is on: none "
                         "(ArduPilot's rule: nothing), read (heartbeats, downloads, read requests; no writes)")
    signing.add_argument("--no-signing-setup", action="store_true",
                         help="refuse SETUP_SIGNING: only the command line or the state file set the key")
    state = parser.add_argument_group("persistence (the vehicle's EEPROM: parameters and missions)")
    state.add_argument("--state-dir", type=Path, metavar="DIR",
                       help="where to keep them (default $XDG_STATE_HOME/slidequad/instance-I)")
    state.add_argument("--wipe", action="store_true", help="start from defaults, forgetting saved state")
    logs = parser.add_argument_group("flight logs (flight.tlog, truth.csv) in a new DIR/YYYY-MM-DD_HH-MM-SS per run")
    where = logs.add_mutually_exclusive_group()
    where.add_argument("--log-dir", type=Path, metavar="DIR", help="where (default: the state dir's logs/)")
    where.add_argument("--no-log", action="store_true", help="write no logs")
    logs.add_argument("--log-rate", type=_log_rate, default=DEFAULT_RATE_HZ, metavar="HZ",
                      help=f"rows per second of truth.csv (default {DEFAULT_RATE_HZ}; must divide 1000)")
    several = parser.add_argument_group("several vehicles (one process each, PX4 multi-vehicle style)")
    several.add_argument("--count", type=int, default=1, metavar="N",
                         help="run N vehicles: instances I..I+N-1, system ids I+1..I+N; --listen/--tcp ports, "
                         "--seed, home, --state-dir and --log-dir shifted per vehicle, --gcs shared")
    several.add_argument("--spacing", type=float, default=3.0, metavar="M",
                         help="with --count: vehicle k starts k x M metres east of --home (default 3)")
    parser.add_argument("--status-interval", type=float, default=1.0, metavar="S",
                        help="wall seconds between status lines (0: none)")
    parser.add_argument("--json-summary", action="store_true", help="print the exit summary as JSON")
    return parser


def timing_of(args) -> str:
    if args.stepped is not None:
        return STEPPED
    return LOCKSTEP if args.lockstep else FREE_RUNNING if args.free_running else PACED


class StatusLine:
    """A task that prints one line of vehicle and loop health every `interval_s` wall seconds."""

    def __init__(self, sitl: Sitl, interval_s: float, out=sys.stdout):
        self.sitl, self.interval_s, self.out = sitl, interval_s, out
        self._last_wall = time.monotonic()

    def __call__(self, now_us: int) -> None:
        wall = time.monotonic()
        if wall - self._last_wall < self.interval_s:
            return
        self._last_wall = wall
        bus = self.sitl.firmware.bus
        status, state = bus.latest("vehicle_status"), bus.latest("vehicle_state")
        n, e, d = state.position_ned_m if state else (math.nan,) * 3
        stats = self.sitl.scheduler.stats.values()
        overruns = sum(s.overruns for s in stats)
        meter = self.sitl.runner.meter
        pace = f"x{meter.factor:.2f}" if meter.factor is not None else "x-"
        if meter.requested is not None:
            pace += f" of {meter.requested:g}"
        if self.sitl.config.timing == FREE_RUNNING:
            worst = max(s.lateness_percentile_us(0.99) for s in stats)
            pace += f", late p99 {worst} us, skipped {sum(s.skipped for s in stats)}"
        print(f"t={now_us / 1e6:9.2f}s mode={status.control_mode.name.lower():12s} "
              f"{'ARMED   ' if status.armed else 'DISARMED'} pos N/E/D={n:7.2f} {e:7.2f} {d:7.2f} m "
              f"{pace}, overruns {overruns}", file=self.out, flush=True)


def _print_summary(summary: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(summary))
        return
    asked = summary["speedup_requested"]
    print(f"simulated {summary['sim_time_s']:.2f} s in {summary['wall_time_s']:.2f} s wall: "
          f"real-time factor {summary['real_time_factor']}x" + (f" ({asked:g}x asked)" if asked else "")
          + f", {summary['skipped_releases']} releases skipped, CPU {summary['cpu_percent']} % of a core")
    signing = summary.get("signing")
    if signing and (signing["enabled"] or signing["key_changes"]):
        print(f"signing {'on' if signing['enabled'] else 'off'} (unsigned: {signing['unsigned']}): "
              f"{signing['signed']} signed, {signing['unsigned_read']} unsigned reads; refused "
              f"{signing['refused_unsigned']} unsigned, {signing['refused_bad_signature']} wrongly signed, "
              f"{signing['refused_replay']} replayed; {signing['key_changes']} key changes, "
              f"{signing['setup_refused']} SETUP_SIGNING refused")
    for name, directions in summary.get("link_impairment", {}).items():
        for direction, c in directions.items():
            print(f"link {name} {direction}: {c['seen']} datagrams, {c['dropped']} dropped, {c['duplicated']} "
                  f"duplicated, {c['reordered']} reordered, {c['delayed']} delayed")
    for name, c in summary.get("link_rx", {}).items():
        if c["datagrams"]:
            print(f"link {name} in: {c['datagrams']} datagrams, {c['messages']} messages, {c['bad_data']} bad, "
                  f"dropped {c['backlog_dropped']} (backlog full) + {c['kernel_dropped']} (socket buffer full), "
                  f"{c['deferred_ticks']} ticks over budget, {c['peers_refused']} from refused peers, "
                  f"{c['peers_replaced']} stale peers replaced")
    print(f"{'task':18s} {'Hz':>5s} {'runs':>8s} {'overruns':>8s} {'skipped':>7s} {'mean us':>8s} "
          f"{'late p50':>8s} {'p99':>6s} {'max':>7s}")
    for t in summary["tasks"]:
        print(f"{t['task']:18s} {t['rate_hz']:5d} {t['runs']:8d} {t['overruns']:8d} {t['skipped']:7d} "
              f"{t['mean_exec_us']:8.1f} {t['lateness_p50_us']:8d} {t['lateness_p99_us']:6d} {t['lateness_max_us']:7d}")


def _print_banner(sitl: Sitl, config: SitlConfig, args) -> None:
    pacing = {LOCKSTEP: "lockstep (flat out)", PACED: f"paced lockstep at {config.speedup:g}x",
              FREE_RUNNING: f"free-running at {config.speedup:g}x (late releases skipped)",
              STEPPED: "stepped (time moves only when told)"}[config.timing]
    logs = f"; logs in {sitl.log_run_dir}" if sitl.log_run_dir is not None else ""
    print(f"slidequad-sitl: vehicle on the ground, disarmed, at {config.home.lat_deg:.7f} "
          f"{config.home.lon_deg:.7f} {config.home.alt_m:.1f} m; {pacing}, seed {args.seed}{logs}", flush=True)
    if config.link is not None:
        print(f"slidequad-sitl: MAVLink system {config.link.system_id}, profile {config.link.profile}; "
              f"state in {config.state_dir}", flush=True)
        for line in sitl.endpoints():
            print(f"  {line}", flush=True)
        if sitl.mavlink.signing.enabled:
            print(f"slidequad-sitl: MAVLink 2 signing on; unsigned peers: {config.link.signing.unsigned}"
                  + ("; SETUP_SIGNING refused" if not config.link.signing.setup else "")
                  + ("" if config.link.signing.key is not None else
                     " (the key stored in the state file; --signing-key with 64 zeros or --wipe turns it off)"),
                  flush=True)
        impairment = config.link.impairment
        if impairment.active:
            print(f"slidequad-sitl: bad radio on the UDP endpoints (seed {args.seed}): "
                  f"up {impairment.up.describe()}; down {impairment.down.describe()}", flush=True)


def _stop(sitl: Sitl) -> None:
    if sitl.stop_requested:  # asked again: the run did not end at the next frame, so interrupt it
        raise KeyboardInterrupt
    print("slidequad-sitl: stopping", file=sys.stderr, flush=True)
    sitl.stop()


def _run(sitl: Sitl, duration_s: float | None, stats_after_s: float) -> None:
    """Run for `duration_s` (None: until stopped), the statistics starting afresh after `stats_after_s`."""
    sitl.start()
    end_us = None if duration_s is None else sitl.now_us() + int(round(duration_s * 1e6))
    if stats_after_s > 0:
        sitl.run_until(sitl.now_us() + int(round(stats_after_s * 1e6)))
        sitl.reset_stats()
    sitl.run_until(end_us)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.lockstep and args.speedup is not None:
        parser.error("--lockstep runs flat out; it takes no --speedup")
    if args.stepped is not None and (args.speedup is not None or args.duration or args.stats_after or args.count != 1):
        parser.error("--stepped runs only when told: it takes no --speedup, --duration, --stats-after or --count")
    if args.instance < 0 or args.instance > 254:
        print("slidequad-sitl: --instance must be 0..254", file=sys.stderr)
        return 2
    if args.count < 1:
        print("slidequad-sitl: --count must be 1 or more", file=sys.stderr)
        return 2
    if args.duration and args.stats_after >= args.duration:
        print("slidequad-sitl: --stats-after must be shorter than --duration", file=sys.stderr)
        return 2
    if args.count > 1:
        return swarm.run(args, main)
    link = None if args.no_mavlink else LinkConfig(args.instance, args.profile, not args.no_default_links,
                                                   tuple(args.gcs), tuple(args.listen), tuple(args.tcp), tuple(args.api),
                                                   impairment_of(args), signing_of(args))
    state_dir = args.state_dir or default_state_dir(args.instance)
    config = SitlConfig(timing=timing_of(args), speedup=args.speedup or 1.0, seed=args.seed, home=args.home,
                        params=dict(args.param), link=link, state_dir=state_dir, wipe=args.wipe,
                        log_dir=None if args.no_log else args.log_dir or state_dir / "logs",
                        log_rate_hz=args.log_rate)
    try:
        sitl = Sitl(config, CompileNotice())
    except (ParamError, OSError) as exc:
        print(f"slidequad-sitl: {exc}", file=sys.stderr)
        return 2
    if args.status_interval > 0:
        sitl.add_task(Task("status_line", StatusLine(sitl, args.status_interval), STATUS_TASK_RATE_HZ, 500, 50))
    # Ctrl-C and SIGTERM (kill, a process manager) stop the run between two frames of the task table,
    # never half-way through a task (a KeyboardInterrupt could land in the middle of a state-file
    # write or a mission transfer)
    previous = {signum: signal.signal(signum, lambda signum, frame: _stop(sitl)) for signum in STOP_SIGNALS}
    try:
        _print_banner(sitl, config, args)
        # the ~130k objects of the boot (modules, numba, pymavlink) live as long as the process: a full
        # collection rescans them all, 38 ms (nine 250 Hz releases skipped) every two minutes or so
        gc.freeze()  # (undone at the end, for a caller that runs main() in its own process)
        if args.stepped is not None:
            serve_stepped(sitl, args.stepped, lambda text: print(text, flush=True))
        else:
            _run(sitl, args.duration, args.stats_after)
    finally:
        gc.unfreeze()
        sitl.close()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    _print_summary(sitl.summary(), args.json_summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
