"""`slidequad-gcs` commands against one `slidequad-sitl` process: files both ways, bad input, params, monitor."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest
from gcs_cli import EXAMPLES, gcs, start_vehicles

from gcs_scripts import mission_client as mc
from gcs_scripts.params_file import read_params
from gcs_scripts.plan_files import PlanItem, read_plan, write_plan


@pytest.fixture
def vehicle(sitl_process):
    return start_vehicles(sitl_process, 1)[0]


def _same_plan_items(a, b) -> bool:
    if len(a.items) != len(b.items):
        return False
    for x, y in zip(a.items, b.items):
        if (x.command, x.frame, x.autocontinue) != (y.command, y.frame, y.autocontinue):
            return False
        numbers = list(zip((*x.params, x.x, x.y, x.z), (*y.params, y.x, y.y, y.z)))
        if not all((math.isnan(p) and math.isnan(q)) or math.isclose(p, q, rel_tol=0, abs_tol=1e-6)
                   for p, q in numbers):
            return False
    return True


def _vehicle_home(vehicle) -> tuple[float, float, float]:
    master = mc.connect(vehicle.url)
    try:
        return mc.home_position(master)
    finally:
        master.close()


def _plan_with_a_jump(tmp_path) -> Path:
    """The paper's waypoints, then a DO_JUMP back to file item 2 (files number items from 1)."""
    paper = read_plan(EXAMPLES / "paper_waypoints.plan")
    jump = PlanItem(177, 2, (2.0, 1.0, 0.0, 0.0), 0.0, 0.0, 0.0)
    path = tmp_path / "jump.plan"
    write_plan(path, dataclasses.replace(paper, items=(*paper.items, jump)))
    return path


def test_plan_to_vehicle_to_waypoints_and_back_preserves_every_item(vehicle, tmp_path):
    for source in (EXAMPLES / "paper_waypoints.plan", EXAMPLES / "figure_eight.plan", _plan_with_a_jump(tmp_path)):
        example = source.name
        planned = read_plan(source)
        # WHEN a .plan is uploaded and the mission downloaded as .waypoints
        assert gcs("--connect", vehicle.url, "upload", str(source)).returncode == 0
        as_wpl = tmp_path / f"{example}.waypoints"
        result = gcs("--connect", vehicle.url, "download", str(as_wpl))
        assert result.returncode == 0, result.stderr
        assert as_wpl.read_text().startswith("QGC WPL 110")
        # AND that file goes up again and comes back as a .plan
        result = gcs("--connect", vehicle.url, "clear")
        assert result.returncode == 0, result.stderr
        result = gcs("--connect", vehicle.url, "upload", str(as_wpl))
        assert result.returncode == 0, result.stderr
        as_plan = tmp_path / f"{example}.again.plan"
        result = gcs("--connect", vehicle.url, "download", str(as_plan))
        assert result.returncode == 0, result.stderr
        # THEN every item survived both trips, and the files carry the vehicle's home (where its
        # estimate put it at boot, not the planned one), as QGC writes it
        home = _vehicle_home(vehicle)
        for path in (as_wpl, as_plan):
            got = read_plan(path)
            assert _same_plan_items(planned, got), (example, path)
            assert got.home == pytest.approx(home, abs=1e-6), (got.home, home)


def test_a_malformed_file_is_named_and_nothing_is_sent(vehicle, tmp_path):
    assert gcs("--connect", vehicle.url, "upload", str(EXAMPLES / "paper_waypoints.plan")).returncode == 0
    broken = tmp_path / "broken.waypoints"
    lines = (EXAMPLES / "paper_waypoints.waypoints").read_text().splitlines()
    fields = lines[2].split("\t")
    fields[3] = "sixteen"  # the command field of the line of item 1
    lines[2] = "\t".join(fields)
    broken.write_text("\n".join(lines) + "\n")
    # WHEN the broken file is uploaded
    result = gcs("--connect", vehicle.url, "upload", str(broken))
    # THEN the error names the file, the line and the field, and the exit status says "bad input"
    assert result.returncode == 2
    assert "broken.waypoints" in result.stderr and "line 3" in result.stderr and "command" in result.stderr
    # AND the vehicle still has the mission it had
    listing = gcs("--connect", vehicle.url, "download")
    assert listing.returncode == 0 and len(listing.stdout.strip().splitlines()) == 4


def test_params_get_set_save_and_load(vehicle, tmp_path):
    url = vehicle.url
    saved = tmp_path / "vehicle.params"
    assert gcs("--connect", url, "params", "save", str(saved)).returncode == 0
    before = read_params(saved)
    assert len(before) > 100 and "SQ_CTRL_MODE" in before
    # a set is echoed with the value the vehicle now holds; an out-of-range one is refused
    result = gcs("--connect", url, "params", "set", "SQ_CTRL_MODE", "1")
    assert result.returncode == 0 and result.stdout.split() == ["SQ_CTRL_MODE", "1"]
    refused = gcs("--connect", url, "params", "set", "SQ_CTRL_MODE", "7")
    assert refused.returncode == 1 and "SQ_CTRL_MODE" in refused.stderr
    # an INT32 parameter: saved as type 6, and a fraction refused before it is sent
    assert "\tSQ_CTRL_MODE\t2\t6" in saved.read_text()
    fraction = gcs("--connect", url, "params", "set", "SQ_CTRL_MODE", "1.5")
    assert fraction.returncode == 1 and "not a whole number" in fraction.stderr
    assert gcs("--connect", url, "params", "get", "SQ_CTRL_MODE").stdout.split() == ["SQ_CTRL_MODE", "1"]
    # loading the saved file puts every value back
    loaded = gcs("--connect", url, "params", "load", str(saved))
    assert loaded.returncode == 0, loaded.stderr
    assert gcs("--connect", url, "params", "get", "SQ_CTRL_MODE").stdout.split() == \
        ["SQ_CTRL_MODE", f"{before['SQ_CTRL_MODE']:.9g}"]
    listing = gcs("--connect", url, "params", "list", "SQ_*")
    assert listing.returncode == 0 and all(line.startswith("SQ_") for line in listing.stdout.splitlines())


def test_monitor_shows_mode_position_attitude_arms_battery_and_link(vehicle):
    result = gcs("--connect", vehicle.url, "monitor", "--duration", "3", "--interval", "1", "--no-redraw")
    assert result.returncode == 0, result.stderr
    last_frame = result.stdout.strip().split("slidequad-gcs monitor")[-1]
    for label in ("mode", "disarmed", "position", "local NED", "attitude", "arms", "battery", "link"):
        assert label in last_frame, last_frame


def test_plot_draws_the_vehicles_own_logs(sitl_process, tmp_path):
    # GIVEN a vehicle that ran for a while, then stopped (its logs are complete)
    vehicle = start_vehicles(sitl_process, 1)[0]
    assert gcs("--connect", vehicle.url, "params", "get", "SQ_CTRL_MODE").returncode == 0
    output = vehicle.process.stop()
    logs = vehicle.process.logs  # where the vehicle said it logs: <its state dir>/logs/<run>
    assert logs.run_dir.parent == logs.state_dir / "logs" and logs.state_dir.parent == tmp_path
    run_dirs = sorted(logs.run_dir.parent.iterdir())
    assert run_dirs == [logs.run_dir], output
    # WHEN both of its logs are plotted
    for log in ("truth.csv", "flight.tlog"):
        out = tmp_path / f"plots-{log}"
        result = gcs("plot", str(run_dirs[0] / log), "--out", str(out))
        # THEN position, attitude, rotor and arm figures are written and named on stdout
        assert result.returncode == 0, result.stderr
        names = sorted(Path(line).name for line in result.stdout.split())
        assert names == ["arms.png", "attitude.png", "position.png", "rotors.png"], (log, names)
        assert all((out / name).stat().st_size > 10_000 for name in names)
    # AND a file that is neither log is refused with a clear message
    bogus = tmp_path / "bogus.csv"
    bogus.write_text("a,b\n1,2\n")
    refused = gcs("plot", str(bogus))
    assert refused.returncode == 2 and "bogus.csv" in refused.stderr


def test_an_ardupilot_style_vehicle_keeps_home_as_item_zero_and_flies_the_same_plan(sitl_process, tmp_path):
    vehicle = start_vehicles(sitl_process, 1, ("--profile", "ardupilot"))[0]
    plan_file = EXAMPLES / "paper_waypoints.plan"
    # WHEN the plan goes up (home prepended as item 0) and comes back as .waypoints
    assert gcs("--connect", vehicle.url, "upload", str(plan_file)).returncode == 0
    back = tmp_path / "back.waypoints"
    assert gcs("--connect", vehicle.url, "download", str(back)).returncode == 0
    # THEN the items are the plan's and the home is the one uploaded as item 0
    planned, got = read_plan(plan_file), read_plan(back)
    assert _same_plan_items(planned, got) and got.home == pytest.approx(planned.home, abs=1e-6)
    # AND fly reports the items by the plan's numbering (seq 1 on the vehicle is item 0 here)
    report_file = tmp_path / "flight.json"
    result = gcs("--connect", vehicle.url, "fly", "--report", str(report_file), "--no-progress", timeout_s=180)
    assert result.returncode == 0, result.stdout + result.stderr
    report = json.loads(report_file.read_text())
    assert report["reached"] == [0, 1, 2, 3] and report["landed"] and report["disarmed"]
