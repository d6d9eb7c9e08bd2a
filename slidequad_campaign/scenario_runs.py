"""One campaign run of a `slidequad-gcs test` scenario: an emulator process, the ground station's
test against it, the report turned into a row's metrics.

Both sides run as the user runs them (`python -m firmware_sim.sitl_cli`, `python -m gcs_scripts.cli
test`) on one loopback link, so a run measures what the scenario file promises a user and the
command it returns reproduces it by hand. The vehicle is paced lockstep: the flight depends on when
the ground station's commands reach it in simulated time, so a run repeats to the client's timing,
not bit for bit (docs/campaigns_scenarios.md gives the measured spread).
"""

from __future__ import annotations

import json
import math
import os
import re
import shlex
import socket
import subprocess
import sys
import time
from pathlib import Path

from gcs_scripts.scenario import ScenarioError, load_scenario

MODE_PARAM = "SQ_CTRL_MODE"
SERVE_TIMEOUT_S = 120.0  # a loaded machine boots the emulator slowly; it never takes this long
STOP_TIMEOUT_S = 15.0
REPRODUCE_DIR = "scenario-run"
CONNECT_TIMEOUT_S = 60.0  # the pasted command starts both at once: the GCS waits for the booting vehicle
_OUTPUT_TAIL_CHARS = 2000


class ScenarioRunError(RuntimeError):
    """The run produced no flight to judge (the vehicle refused, the client failed); the message says why."""


def check_scenario(path: Path, mode_set_by_campaign: bool) -> None:
    """Raise ScenarioError if `path` cannot be flown as a campaign run: a bad file, or a scenario that
    sets the control mode itself while the campaign sets it too (one of them would silently lose)."""
    scenario = load_scenario(path)
    if not mode_set_by_campaign:
        return
    where = ["[params]"] if MODE_PARAM in scenario.params else []
    where += [f"[[change]] {n}" for n, change in enumerate(scenario.changes) if MODE_PARAM in change.params]
    if where:
        raise ScenarioError(f"{path}: {' and '.join(where)} sets {MODE_PARAM} itself: leave `modes` out of the "
                            f"campaign, or use a scenario that does not")


def run_scenario(path: Path, seed: int, params: dict[str, float], speedup: float, timeout_s: float,
                 work_dir: Path) -> tuple[dict, str]:
    """Fly the scenario at `path` against a fresh vehicle booted with `seed` and `params`; return
    (metrics, the shell command that reproduces the run). Everything the run writes (vehicle state
    and logs, the ground station's report and tlog, both outputs) stays in `work_dir`. The emulator
    is always stopped, whatever happens."""
    path, work_dir = Path(path).resolve(), Path(work_dir).resolve()
    work_dir.mkdir(parents=True, exist_ok=True)
    port = _free_udp_port()
    sitl_args, gcs_args = _arguments(path, seed, params, speedup, port, work_dir)
    # the command a user pastes writes into ./scenario-run instead of this run's temporary directory
    sitl_shown, gcs_shown = _arguments(path, seed, params, speedup, port, Path(REPRODUCE_DIR))
    command = f"{shlex.join(['slidequad-sitl', *sitl_shown])} & {shlex.join(['slidequad-gcs', *gcs_shown])}; kill %1"
    out_dir = work_dir / "gcs"
    report_file = out_dir / "report.json"
    report_file.unlink(missing_ok=True)  # an earlier run's report must not be taken for this one's
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    sitl_log = work_dir / "sitl.log"
    with sitl_log.open("w") as log:
        sitl = subprocess.Popen([sys.executable, "-m", "firmware_sim.sitl_cli", *sitl_args], stdin=subprocess.DEVNULL,
                                stdout=log, stderr=subprocess.STDOUT, env=env)
    try:
        _wait_until_serving(sitl, sitl_log)
        status, output = _run_gcs(gcs_args, path.name, timeout_s, env, work_dir / "gcs.log")
    finally:
        _stop(sitl)
    report = json.loads(report_file.read_text()) if report_file.exists() else None
    if report is None:
        raise ScenarioRunError(f"slidequad-gcs test {path.name} exited with status {status} without a report:\n"
                               f"{output[-_OUTPUT_TAIL_CHARS:]}")
    if report.get("flight") is None:
        raise ScenarioRunError(f"{path.name}: no flight: {report.get('error') or 'the report has none'}")
    return _metrics_of(report), command


def _arguments(path: Path, seed: int, params: dict[str, float], speedup: float, port: int,
               work_dir: Path) -> tuple[list[str], list[str]]:
    """(slidequad-sitl's, slidequad-gcs's) arguments for a run writing into `work_dir`."""
    gcs_args = ["--connect", f"udpout:127.0.0.1:{port}", "--connect-timeout", f"{CONNECT_TIMEOUT_S:g}",
                "test", str(path), "--out", str(work_dir / "gcs"), "--no-plots", "--no-progress"]
    return _sitl_args(seed, params, speedup, port, work_dir), gcs_args


def _sitl_args(seed: int, params: dict[str, float], speedup: float, port: int, work_dir: Path) -> list[str]:
    args = ["--speedup", _number(speedup), "--seed", str(seed)]
    for name, value in params.items():
        args += ["--param", f"{name}={_number(value)}"]
    return [*args, "--state-dir", str(work_dir / "state"), "--wipe", "--log-dir", str(work_dir / "logs"),
            "--no-default-links", "--listen", f"127.0.0.1:{port}", "--status-interval", "0"]


def _number(value: float) -> str:
    """The shortest text that reads back as exactly `value` (1 for 1.0: the command stays readable)."""
    value = float(value)
    return str(int(value)) if value.is_integer() else repr(value)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _wait_until_serving(sitl: subprocess.Popen, log: Path) -> None:
    """Until the banner has listed the endpoints (they are bound by then)."""
    deadline = time.monotonic() + SERVE_TIMEOUT_S
    while time.monotonic() < deadline:
        lines = log.read_text().splitlines()
        if any("state in" in line for line in lines) and any(line.startswith("  ") for line in lines):
            return
        if sitl.poll() is not None:
            raise ScenarioRunError(f"slidequad-sitl exited with status {sitl.returncode} before serving:\n"
                                   f"{log.read_text()[-_OUTPUT_TAIL_CHARS:]}")
        time.sleep(0.05)
    raise ScenarioRunError(f"slidequad-sitl did not serve within {SERVE_TIMEOUT_S:g} s:\n"
                           f"{log.read_text()[-_OUTPUT_TAIL_CHARS:]}")


def _run_gcs(gcs_args: list[str], scenario: str, timeout_s: float, env: dict, log: Path) -> tuple[int, str]:
    """(exit status, output) of `slidequad-gcs ARGS`; killed, and ScenarioRunError, after `timeout_s`."""
    try:
        done = subprocess.run([sys.executable, "-m", "gcs_scripts.cli", *gcs_args], stdin=subprocess.DEVNULL,
                              capture_output=True, text=True, env=env, timeout=timeout_s)
    except subprocess.TimeoutExpired as exc:
        output = _text(exc.stdout) + _text(exc.stderr)
        log.write_text(output)
        raise ScenarioRunError(f"slidequad-gcs test {scenario} did not finish within {timeout_s:g} s"
                               + (f":\n{output[-_OUTPUT_TAIL_CHARS:]}" if output else "")) from None
    log.write_text(done.stdout + done.stderr)
    return done.returncode, done.stdout + done.stderr


def _text(output) -> str:
    return output.decode(errors="replace") if isinstance(output, bytes) else output or ""


def _stop(sitl: subprocess.Popen) -> None:
    """SIGTERM (a clean exit: logs closed, state saved), then SIGKILL if it hangs."""
    if sitl.poll() is None:
        sitl.terminate()
    try:
        sitl.wait(timeout=STOP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        sitl.kill()
        sitl.wait()


def _metrics_of(report: dict) -> dict:
    """The flat scalar metrics of a `slidequad-gcs test` report that has a flight. Distances the flight
    could not measure (the first item never reached) are NaN."""
    flight, checks = report["flight"], report["checks"]
    expected = next(c["expected"] for c in checks if c["check"] == "reached")
    approaches = [_float(flight["items"][i]["closest_approach_m"]) for i in expected]
    metrics = {
        "completed": bool(report["passed"]),
        "tracking_error_rms_m": _float(flight["rms_cross_track_m"]),
        "cross_track_max_m": _float(flight["max_cross_track_m"]),
        "peak_arm_displacement_m": _float(flight["max_arm_displacement_m"]),
        "mission_time_s": _float(flight["mission_time_s"]),
        "reached_count": sum(1 for i in expected if i in flight["reached"]),
        "items_expected": len(expected),
        "closest_approach_max_m": math.nan if any(map(math.isnan, approaches)) else max(approaches),
        "landed": bool(flight["landed"]),
        "disarmed": bool(flight["disarmed"]),
    }
    for check in checks:
        metrics[f"check.{re.sub(r'[^0-9A-Za-z]+', '_', check['check']).strip('_')}"] = bool(check["passed"])
    return metrics


def _float(value) -> float:
    return math.nan if value is None else float(value)
