"""`slidequad-gcs test --stepped` against `slidequad-sitl --stepped`: the ground station's waits run the
vehicle's simulated time through its control channel, so a scenario flown twice is the same run."""

from __future__ import annotations

import re
import time

import pytest
from conftest import free_port
from gcs_cli import SCENARIOS, gcs

CONTROL_LINE = re.compile(r"control channel tcp 127\.0\.0\.1:(\d+)")


def _stepped_vehicle(sitl_process, seed: int) -> tuple[int, int]:
    """A stepped vehicle listening on a free UDP port: (MAVLink port, control port)."""
    port = free_port()
    process = sitl_process(["--stepped", "--no-default-links", "--listen", f"127.0.0.1:{port}",
                            "--seed", str(seed), "--no-log"])
    deadline = time.monotonic() + 60
    while (found := CONTROL_LINE.search(process.output)) is None:
        assert time.monotonic() < deadline and process.running, process.output
        time.sleep(0.05)
    return port, int(found.group(1))


# a mission (the ground station follows it) and live control (it streams setpoints on the vehicle's clock)
@pytest.mark.parametrize("scenario", ["paper_waypoints_conventional", "offboard_live_control"])
def test_a_scenario_flown_twice_stepped_gives_the_same_report_to_the_last_figure(sitl_process, tmp_path, scenario):
    reports = []
    for run in range(2):
        # GIVEN a fresh stepped vehicle of the same seed each time
        port, control = _stepped_vehicle(sitl_process, seed=1)
        out = tmp_path / f"run{run}"
        # WHEN the same scenario is flown through its control channel
        done = gcs("--connect", f"udpout:127.0.0.1:{port}", "test", str(SCENARIOS / f"{scenario}.toml"),
                   "--stepped", str(control), "--out", str(out), "--no-progress", "--no-plots", timeout_s=600)
        assert done.returncode == 0, done.stdout + done.stderr
        reports.append((out / "report.json").read_bytes())
    # THEN it passed, and both reports are the same bytes: every check, every item's time and
    #      closest approach, the cross-track figures, the ground station's own clock (simulated here)
    assert b'"passed": true' in reports[0]
    assert reports[0] == reports[1]
