"""The examples a ground-station developer starts from (examples/tests) run as that developer runs
them: pytest in its own process on that directory, the plugin found by its entry point (or named
with -p where this checkout is not installed), under pytest-xdist; and the run-by-name examples show
what a failing test's report carries and what happens to a vehicle a test leaves running."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from importlib.metadata import entry_points
from pathlib import Path

from tests.testing.kit_leftovers import processes_mentioning

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples" / "tests"


def _pytest(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    installed = any(ep.value == "slidequad_testing.plugin" for ep in entry_points(group="pytest11"))
    plugin = [] if installed else ["-p", "slidequad_testing.plugin"]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run([sys.executable, "-m", "pytest", *plugin, "--basetemp", str(tmp_path / "run"),
                           "-p", "no:cacheprovider", "--slidequad-speedup", "4", *args],
                          cwd=EXAMPLES, capture_output=True, text=True, timeout=540, env=env)


def test_the_examples_pass_on_two_xdist_workers_and_leave_no_vehicle_behind(tmp_path):
    done = _pytest(tmp_path, "-n", "2", "-q")
    assert done.returncode == 0, done.stdout[-6000:] + done.stderr[-3000:]
    assert "5 passed" in done.stdout  # pymavlink on px4 and ardupilot, MAVSDK, two swarm tests
    assert processes_mentioning(str(tmp_path)) == []


def test_a_failing_test_reports_its_vehicles_logs_and_texts_and_a_forgotten_vehicle_is_stopped(tmp_path):
    junit = tmp_path / "junit.xml"
    done = _pytest(tmp_path, "-n", "0", "failing_example.py", "left_running_example.py", f"--junitxml={junit}")
    out = done.stdout
    assert done.returncode == 1 and "1 failed, 1 passed" in out, out[-6000:] + done.stderr[-3000:]
    # the failure's report: where the logs are, the vehicle's last words, its output
    section = out[out.index("slidequad vehicles"):]
    assert "sysid 1: logs in " in section and "flight.tlog, truth.csv; onboard: " in section
    assert ".ulg" in section  # the onboard log of the arming
    assert "INFO: Disarmed by auto preflight disarming" in section
    assert "slidequad-sitl: vehicle on the ground" in section
    # the CI's view: the log directory as a property of the failed test case
    case = next(c for c in ET.parse(junit).getroot().iter("testcase") if c.find("failure") is not None)
    properties = {p.get("name"): p.get("value") for p in case.iter("property")}
    assert Path(properties["slidequad_logs_sysid1"], "flight.tlog").is_file()
    # the forgotten vehicle: warned at its test's teardown, stopped at the session's end
    assert "SlidequadVehicleLeftRunning" in out and "left <slidequad vehicle, px4" in out
    assert "slidequad: stopped <slidequad vehicle, px4" in out
    assert processes_mentioning(str(tmp_path)) == []
