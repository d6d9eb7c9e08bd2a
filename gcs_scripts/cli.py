"""`slidequad-gcs`: plan, fly, watch and test missions against a vehicle, over MAVLink only.

    slidequad-gcs upload examples/paper_waypoints.plan
    slidequad-gcs download mission.waypoints
    slidequad-gcs fly examples/paper_waypoints.plan --report flight.json
    slidequad-gcs fly --vehicle 1=a.plan --vehicle 2=b.plan --vehicle 3=c.plan --relocate
    slidequad-gcs monitor
    slidequad-gcs joystick                      # fly on the keyboard (MANUAL_CONTROL / RC_CHANNELS_OVERRIDE)
    slidequad-gcs params save vehicle.params
    slidequad-gcs test examples/scenarios/paper_waypoints_combined.toml --out results/
    slidequad-gcs --connect udpout:127.0.0.1:14560 test SCENARIO.toml --stepped 5555   # slidequad-sitl --stepped 5555
    slidequad-gcs plot ~/.local/state/slidequad/instance-0/logs/<run>/truth.csv
    slidequad-gcs logs list                     # the vehicle's onboard logs (ULog, DataFlash)
    slidequad-gcs logs download 0 --out logs/   # then: slidequad-gcs plot logs/log_0.ulg
    slidequad-gcs --signing-passphrase "correct horse" params set MPC_XY_VEL_MAX 3   # a signed vehicle

Exit status: 0 success, 1 the vehicle refused or a test failed, 2 bad input (nothing was sent).
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import math
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from gcs_scripts import log_client
from gcs_scripts import mission_client as mc
from gcs_scripts import monitor, param_client, scenario
from gcs_scripts.mission_flight import TRACK_RATES_HZ, MissionTracker, arm_and_start, fly, tracking
from gcs_scripts.params_file import ParamsFileError, read_params, write_params
from gcs_scripts.plan_files import Plan, PlanFileError, read_plan, write_plan
from gcs_scripts.plan_geometry import relocated
from gcs_scripts.step_client import StepClient

DEFAULT_CONNECT = "udpin:0.0.0.0:14550"  # where PX4-style vehicles send their GCS link


class UsageError(Exception):
    """Bad input found before anything was sent to the vehicle (exit status 2)."""


def _connect(args, stepper=None):
    master = mc.connect(args.connect, timeout_s=args.connect_timeout, sysid=args.sysid, key=args.signing_key,
                        stepper=stepper)
    if args.tlog:
        master.setup_logfile(str(args.tlog), mode="wb")
    return master


def _read_plan(path: Path) -> Plan:
    try:
        return read_plan(path)
    except (PlanFileError, OSError) as exc:
        raise UsageError(str(exc)) from None


def cmd_upload(args) -> int:
    plan = _read_plan(args.file)
    master = _connect(args)
    try:
        if args.relocate:
            plan = relocated(plan, mc.home_position(master))
        mc.upload_plan(master, plan)
    finally:
        master.close()
    print(f"uploaded {len(plan.items)} items, {len(plan.fence)} fence items and {len(plan.rally)} rally points "
          f"to vehicle {master.target_system}")
    return 0


def cmd_download(args) -> int:
    if args.file is not None and args.file.suffix not in (".plan", ".waypoints", ".txt"):
        raise UsageError(f"{args.file}: write .plan or .waypoints")
    master = _connect(args)
    try:
        plan = mc.download_plan(master)
    finally:
        master.close()
    if args.file is None:
        titled = bool(plan.fence or plan.rally)  # a mission alone is listed as it always was
        for title, items in (("mission", plan.items), ("geofence", plan.fence), ("rally points", plan.rally)):
            if titled and (items or title == "mission"):
                print(f"{title}:")
            for seq, item in enumerate(items):
                name = mc.mavlink.enums["MAV_CMD"].get(item.command)
                print(f"{seq:4d} {name.name if name else item.command:28s} frame {item.frame:2d} "
                      f"x {item.x:.7f} y {item.y:.7f} z {item.z:.2f} params {list(item.params)}")
    else:
        try:
            write_plan(args.file, plan)
        except PlanFileError as exc:
            raise UsageError(str(exc)) from None
        print(f"downloaded {len(plan.items)} items, {len(plan.fence)} fence items and {len(plan.rally)} rally points "
              f"to {args.file}")
    return 0


def cmd_clear(args) -> int:
    master = _connect(args)
    try:
        mc.clear_mission(master)
    finally:
        master.close()
    print(f"cleared the mission of vehicle {master.target_system}")
    return 0


def _vehicle_plans(args) -> dict[int | None, Plan]:
    """Which plan each vehicle flies: `--vehicle SYSID=FILE` pairs, or FILE for the one vehicle."""
    plans: dict[int | None, Plan] = {}
    for entry in args.vehicle:
        sysid, sep, path = entry.partition("=")
        if not sep or not sysid.isdigit() or not 1 <= int(sysid) <= 255:
            raise UsageError(f"--vehicle {entry!r}: expected SYSID=FILE")
        plans[int(sysid)] = _read_plan(Path(path))
    if args.file is not None:
        if plans:
            raise UsageError("give a FILE or --vehicle pairs, not both")
        plans[None] = _read_plan(args.file)
    return plans


def cmd_fly(args) -> int:
    plans = _vehicle_plans(args)
    master = _connect(args)
    trackers = []
    try:
        sysids = list(plans) if plans and None not in plans else [master.target_system]
        if len(sysids) > 1:
            mc.wait_vehicles(master, len(sysids))
        for sysid in sysids:
            with mc.targeting(master, sysid):
                trackers.append(_prepare(master, sysid, plans.get(sysid, plans.get(None)), args))
        error = None
        with tracking(master, trackers):
            arm_and_start(master, trackers)
            try:
                fly(master, trackers, args.timeout, progress=not args.no_progress)
            except mc.GcsError as exc:
                error = str(exc)
    finally:
        master.close()
    reports = [t.report() for t in trackers]
    for report in reports:
        print("\n".join(_flight_lines(report)))
    if args.report:
        args.report.write_text(json.dumps(reports if len(reports) > 1 else reports[0], indent=2) + "\n")
    if error:
        print(f"slidequad-gcs: {error}", file=sys.stderr)
    ok = error is None and all(r["all_reached"] and not r["errors"] and (r["disarmed"] or args.no_land)
                               for r in reports)
    return 0 if ok else 1


def _prepare(master, sysid: int, plan: Plan | None, args) -> MissionTracker:
    """Wait until armable, upload (if a plan is given) and build the tracker of vehicle `sysid`."""
    mc.wait_armable(master, timeout_s=60.0)
    origin, home = mc.local_origin(master), mc.home_position(master)
    if plan is None:
        plan = mc.download_plan(master)
        if not plan.items:
            raise mc.GcsError(f"vehicle {sysid} has no mission: give a plan file")
    else:
        if args.relocate:
            plan = relocated(plan, home)
        mc.upload_plan(master, plan)
    first_seq = 1 if mc.item_zero_is_home(master) else 0
    mc.set_message_rates(master, TRACK_RATES_HZ)
    return MissionTracker(master, sysid, list(plan.items), origin, home[2], first_seq, not args.no_land)


def _flight_lines(report: dict) -> list[str]:
    lines = [f"vehicle {report['sysid']}: reached {len(report['reached'])} items"
             f"{'' if report['all_reached'] else ' (NOT all)'}, mission time {report['mission_time_s']} s "
             f"(to the last item; {report['wall_time_s']} s on this clock to the disarm), "
             f"max cross-track {report['max_cross_track_m']} m, landed {report['landed']}, "
             f"disarmed {report['disarmed']}"]
    for item in report["items"]:
        reached = f"{item['reached_s']:7.2f} s" if item["reached_s"] is not None else "     -   "
        closest = f"closest {item['closest_approach_m']:.3f} m" if item["closest_approach_m"] is not None else ""
        lines.append(f"  {item['seq']:3d} {item['command']:26s} {reached}  {closest}")
    lines.extend(f"  error: {e}" for e in report["errors"])
    return lines


def cmd_monitor(args) -> int:
    master = _connect(args)
    try:
        monitor.run(master, args.duration, args.interval, sys.stdout,
                    redraw=sys.stdout.isatty() and not args.no_redraw)
    except KeyboardInterrupt:
        pass
    finally:
        master.close()
    return 0


def cmd_joystick(args) -> int:
    from gcs_scripts import joystick
    if not (sys.stdin.isatty() and sys.stdout.isatty()):
        raise UsageError("joystick needs a terminal (keys in, the status panel out)")
    master = _connect(args)
    session = None
    try:
        autopilot = mc.autopilot_type(master)
        channels = (joystick.stick_channels(master) if autopilot == mc.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
                    else joystick.DEFAULT_CHANNELS)
        panel = joystick.StickPanel(spring_s=args.spring)
        session = joystick.JoystickSession(master, autopilot, panel, args.rate, channels)
        joystick.run_terminal(session)
    except KeyboardInterrupt:
        pass
    finally:
        master.close()
    if session is not None:
        print(f"joystick: {session.sent} stick messages sent; last seen {session.status_line()}")
    return 0


def cmd_params(args) -> int:
    if args.action == "load":
        try:
            values = read_params(args.file)
        except (ParamsFileError, OSError) as exc:
            raise UsageError(str(exc)) from None
    if args.action == "set" and not math.isfinite(args.value):
        raise UsageError(f"{args.name}: the value must be finite")
    master = _connect(args)
    try:
        return _params_action(master, args, values if args.action == "load" else None)
    finally:
        master.close()


def _params_action(master, args, values: dict[str, float] | None) -> int:
    if args.action == "list":
        for name, param in sorted(param_client.fetch_all(master).items()):
            if not args.pattern or any(fnmatch.fnmatchcase(name, p.upper()) for p in args.pattern):
                print(f"{name:16s} {param.value:.9g}")
    elif args.action == "get":
        print(f"{args.name.upper():16s} {param_client.get(master, args.name.upper()).value:.9g}")
    elif args.action == "set":
        try:
            held = param_client.set(master, args.name.upper(), args.value)
        except (param_client.ParamRefused, ValueError) as exc:  # ValueError: not of the parameter's type
            print(f"slidequad-gcs: {exc}", file=sys.stderr)
            return 1
        print(f"{args.name.upper():16s} {held:.9g}")
    elif args.action == "save":
        params = param_client.fetch_all(master)
        write_params(args.file, {n: p.value for n, p in params.items()}, sysid=master.target_system,
                     types={n: p.type for n, p in params.items()})
        print(f"saved {len(params)} parameters to {args.file}")
    else:
        refused = []
        for name, value in values.items():
            try:
                param_client.set(master, name, value)
            except (param_client.ParamRefused, mc.GcsError, ValueError) as exc:
                refused.append(f"{name}: {exc}")
        print(f"loaded {len(values) - len(refused)} of {len(values)} parameters from {args.file}")
        for line in refused:
            print(f"  refused {line}", file=sys.stderr)
        return 1 if refused else 0
    return 0


def cmd_test(args) -> int:
    try:
        test = scenario.load_scenario(args.scenario)
    except scenario.ScenarioError as exc:
        raise UsageError(str(exc)) from None
    out_dir = args.out or Path("scenario-results") / args.scenario.stem
    out_dir.mkdir(parents=True, exist_ok=True)
    if args.tlog is None:
        args.tlog = out_dir / "gcs.tlog"
    stepper = StepClient(args.stepped, connect_timeout_s=args.connect_timeout) if args.stepped is not None else None
    try:
        master = _connect(args, stepper)
        try:
            report = scenario.run(master, test, out_dir, progress=not args.no_progress, plots=not args.no_plots)
        finally:
            master.close()
    finally:
        if stepper is not None:
            stepper.close()
    print("\n".join(scenario.summary_lines(report)))
    print(f"report: {out_dir / 'report.json'} (JUnit XML: {out_dir / 'report.xml'})")
    return 0 if report["passed"] else 1


def cmd_plot(args) -> int:
    from gcs_scripts.log_plots import plot_log
    out_dir = args.out or args.log.parent
    try:
        paths = plot_log(args.log, out_dir)
    except (OSError, ValueError, ImportError) as exc:
        raise UsageError(f"{args.log}: {exc}") from None
    for path in paths:
        print(path)
    return 0


def _log_suffix(master) -> str:
    """What the vehicle's logs are: ULog from PX4, DataFlash from ArduPilot."""
    heartbeat = master.messages.get("HEARTBEAT")
    return ".bin" if heartbeat is not None and heartbeat.autopilot == mc.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA else ".ulg"


def cmd_logs(args) -> int:
    if args.action == "download" and args.id != "all" and not args.id.isdigit():
        raise UsageError(f"logs download {args.id!r}: a log id from `logs list`, or all")
    master = _connect(args)
    try:
        entries = log_client.list_logs(master)
        if args.action == "list":
            for entry in entries:
                stamp = datetime.fromtimestamp(entry.time_utc, tz=timezone.utc).strftime("%Y-%m-%d %H:%M:%S")
                print(f"{entry.id:5d} {entry.size:12d} B  {stamp} UTC")
            print(f"{len(entries)} logs")
        elif args.action == "erase":
            log_client.erase_logs(master)
            left = log_client.list_logs(master)
            print(f"erased {len(entries) - len(left)} logs; {len(left)} left")
        else:
            chosen = entries if args.id == "all" else [e for e in entries if e.id == int(args.id)]
            if not chosen:
                raise mc.GcsError(f"no log {args.id} on the vehicle (ids: {[e.id for e in entries]})")
            out = args.out or Path(".")
            out.mkdir(parents=True, exist_ok=True)
            for entry in chosen:
                started = time.monotonic()
                data = log_client.download_log(master, entry)
                path = out / f"log_{entry.id}{_log_suffix(master)}"
                path.write_bytes(data)
                seconds = time.monotonic() - started
                print(f"{path}: {len(data)} B in {seconds:.1f} s ({len(data) / 1e6 / max(seconds, 1e-9):.2f} MB/s)")
    finally:
        master.close()
    return 0


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive number")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not value >= 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} must be zero or a positive number")
    return value


def _signing_key_hex(text: str) -> bytes:
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != 32:
        raise argparse.ArgumentTypeError(f"a signing key is 64 hex digits, not {text!r}")
    return key


def _stepped_address(text: str) -> tuple[str, int]:
    """[HOST:]PORT of a stepped vehicle's control channel (HOST default 127.0.0.1)."""
    host, _, port = text.rpartition(":")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected [HOST:]PORT, got {text!r}")
    return host or "127.0.0.1", int(port)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="slidequad-gcs", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--connect", default=DEFAULT_CONNECT,
                        help=f"pymavlink connection string (default {DEFAULT_CONNECT}; e.g. udpout:HOST:14560, "
                             "tcp:HOST:5760)")
    parser.add_argument("--sysid", type=int, help="talk to this vehicle (default: the first heard)")
    parser.add_argument("--connect-timeout", type=_positive, default=15.0, metavar="S",
                        help="wait this long for a heartbeat")
    parser.add_argument("--tlog", type=Path, metavar="FILE", help="log what the vehicle sends here (.tlog)")
    signing = parser.add_mutually_exclusive_group()
    signing.add_argument("--signing-passphrase", dest="signing_key", type=_signing_key, metavar="TEXT",
                         help="sign with MAVProxy's key for TEXT, and accept only what the vehicle signs with it")
    signing.add_argument("--signing-key", dest="signing_key", type=_signing_key_hex, metavar="HEX64",
                         help="the same with the key as 64 hex digits")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    upload = sub.add_parser("upload", help="upload a .plan or .waypoints mission")
    upload.add_argument("file", type=Path)
    upload.add_argument("--relocate", action="store_true", help="move the plan to the vehicle's home")
    upload.set_defaults(handler=cmd_upload)

    download = sub.add_parser("download", help="download the mission (to FILE, .plan or .waypoints; else print)")
    download.add_argument("file", type=Path, nargs="?")
    download.set_defaults(handler=cmd_download)

    sub.add_parser("clear", help="clear the vehicle's mission").set_defaults(handler=cmd_clear)

    fly_p = sub.add_parser("fly", help="upload (if given), arm, fly the mission, land and report")
    fly_p.add_argument("file", type=Path, nargs="?", help="the plan (default: the mission on the vehicle)")
    fly_p.add_argument("--vehicle", action="append", default=[], metavar="SYSID=FILE",
                       help="fly several vehicles on this connection (repeatable)")
    fly_p.add_argument("--relocate", action="store_true", help="fly each plan from its vehicle's home")
    fly_p.add_argument("--no-land", action="store_true", help="hold at the last item instead of landing")
    fly_p.add_argument("--timeout", type=_positive, default=300.0, metavar="S", help="wall seconds for the flight")
    fly_p.add_argument("--report", type=Path, metavar="FILE", help="write the report as JSON")
    fly_p.add_argument("--no-progress", action="store_true", help="no progress bar")
    fly_p.set_defaults(handler=cmd_fly)

    mon = sub.add_parser("monitor", help="live telemetry view")
    mon.add_argument("--duration", type=_positive, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    mon.add_argument("--interval", type=_positive, default=0.5, metavar="S", help="redraw interval")
    mon.add_argument("--no-redraw", action="store_true", help="print frames one after another")
    mon.set_defaults(handler=cmd_monitor)

    stick = sub.add_parser("joystick", help="fly with the keyboard as a joystick (a terminal panel)")
    stick.add_argument("--rate", type=_positive, default=25.0, metavar="HZ", help="stick messages per second")
    stick.add_argument("--spring", type=_non_negative, default=0.7, metavar="S",
                       help="roll, pitch and yaw centre after S seconds without a press (0: never)")
    stick.set_defaults(handler=cmd_joystick)

    params = sub.add_parser("params", help="list, get, set, save or load parameters (.params files)")
    actions = params.add_subparsers(dest="action", required=True, metavar="ACTION")
    listing = actions.add_parser("list", help="all parameters (optionally matching glob patterns)")
    listing.add_argument("pattern", nargs="*", help="e.g. 'MPC_*'")
    actions.add_parser("get").add_argument("name")
    setting = actions.add_parser("set")
    setting.add_argument("name")
    setting.add_argument("value", type=float)
    actions.add_parser("save", help="QGC format; .parm/.param: MAVProxy format").add_argument("file", type=Path)
    actions.add_parser("load", help="QGC or MAVProxy format").add_argument("file", type=Path)
    params.set_defaults(handler=cmd_params)

    test = sub.add_parser("test", help="run a scripted mission scenario (TOML) and judge it")
    test.add_argument("scenario", type=Path)
    test.add_argument("--out", type=Path, metavar="DIR", help="report.json, its JUnit XML report.xml, plots and gcs.tlog go here")
    test.add_argument("--no-plots", action="store_true")
    test.add_argument("--no-progress", action="store_true")
    test.add_argument("--stepped", type=_stepped_address, metavar="[HOST:]PORT",
                      help="drive a stepped vehicle (slidequad-sitl --stepped PORT) through its control channel: "
                      "every wait counts simulated time, and the run is the same run every time")
    test.set_defaults(handler=cmd_test)

    logs = sub.add_parser("logs", help="list, download or erase the vehicle's onboard logs (LOG_* messages)")
    log_actions = logs.add_subparsers(dest="action", required=True, metavar="ACTION")
    log_actions.add_parser("list", help="id, size and time of each log")
    fetch = log_actions.add_parser("download", help="download log ID (or all) as log_ID.ulg / .bin")
    fetch.add_argument("id", metavar="ID|all")
    fetch.add_argument("--out", type=Path, metavar="DIR", help="where the logs go (default: here)")
    log_actions.add_parser("erase", help="erase every log on the vehicle")
    logs.set_defaults(handler=cmd_logs)

    plot = sub.add_parser("plot", help="plot a truth.csv, .tlog, .ulg or DataFlash .bin log (needs the plot extra)")
    plot.add_argument("log", type=Path)
    plot.add_argument("--out", type=Path, metavar="DIR", help="where the PNGs go (default: beside the log)")
    plot.set_defaults(handler=cmd_plot)
    return parser


def _signing_key(passphrase: str) -> bytes:
    try:
        return mc.signing_key(passphrase)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.handler(args)
    except UsageError as exc:
        print(f"slidequad-gcs: {exc}", file=sys.stderr)
        return 2
    except mc.GcsError as exc:
        print(f"slidequad-gcs: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
