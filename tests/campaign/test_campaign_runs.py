"""A small campaign through every executor, its determinism and reproducing commands, resuming after
an interruption, and a worker killed mid-run."""

from __future__ import annotations

import json
import multiprocessing
import os
import shlex
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from slidequad_campaign import cli, executors
from slidequad_campaign.journal import Journal
from slidequad_campaign.runner import flatten
from slidequad_campaign.spec import load_campaign

SMALL = """
name = "small"
scenario = "paper:waypoints"
modes = ["conventional", "combined"]
seeds = [1, 2]
[options]
waypoint_timeout_s = 15.0
[fault]
at_s = 5.0
params = { SIM_MOT_FAIL = 2, SIM_MOT_LOSS = 0.1 }
"""


# for what only counts runs and compares rows: each run ends 1 s after take-off (its first leg unsettled)
SHORT = """
name = "short"
scenario = "paper:waypoints"
modes = ["conventional", "combined"]
seeds = [1, 2]
[options]
feed = "ekf"
waypoint_timeout_s = 1.0
"""


def _spec(tmp_path, text: str = SMALL, name: str = "small.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _metrics(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.set_index("run_id").sort_index()[[c for c in frame.columns if c.startswith("m.")]]


@pytest.fixture(scope="module")
def serial_results(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("serial")
    assert cli.main([str(_spec(tmp_path)), "--out", str(tmp_path / "out"), "--workers", "1", "--no-progress"]) == 0
    return tmp_path / "out"


@pytest.fixture(scope="module")
def short_serial(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("short")
    assert cli.main([str(_spec(tmp_path, SHORT)), "--out", str(tmp_path / "out"), "--workers", "1",
                     "--no-progress"]) == 0  # every run ends unreached: a flight, not a failed run
    table = pd.read_parquet(tmp_path / "out" / "results.parquet")
    assert set(table["status"]) == {"ok"} and not table["m.completed"].any()
    return tmp_path / "out"


@pytest.mark.slow
def test_every_run_is_a_row_with_its_metrics_in_parquet_and_csv(serial_results):
    parquet = pd.read_parquet(serial_results / "results.parquet")
    csv = pd.read_csv(serial_results / "results.csv")
    assert len(parquet) == len(csv) == 4
    assert set(parquet["status"]) == {"ok"}
    assert sorted(zip(parquet["mode"], parquet["seed"])) == [("combined", 1), ("combined", 2),
                                                           ("conventional", 1), ("conventional", 2)]
    assert (parquet["option.fault.SIM_MOT_LOSS"] == 0.1).all()
    # a 10 % loss of one rotor is survived by both modes (bench_rotor_loss: 0.20 and 0.22 at worst)
    assert parquet["m.completed"].all() and parquet["m.fault_survival.survived"].all()
    assert (parquet["m.peak_arm_displacement_m"][parquet["mode"] == "conventional"] == 0).all()
    assert (parquet["m.peak_arm_displacement_m"][parquet["mode"] == "combined"] > 0.005).all()
    assert parquet["m.tracking_error_rms_m"].between(0.03, 0.3).all()
    pd.testing.assert_frame_equal(_metrics(parquet), _metrics(csv), check_dtype=False)


@pytest.mark.slow
def test_each_row_s_command_reproduces_its_metrics_bit_for_bit(serial_results):
    row = pd.read_parquet(serial_results / "results.parquet").iloc[-1]
    argv = shlex.split(row["command"])
    assert argv[0] == "slidequad-paper"
    done = subprocess.run([sys.executable, "-m", "firmware_sim.paper.cli", *argv[1:]], capture_output=True,
                          text=True, timeout=120, check=True)
    printed = flatten(json.loads(done.stdout))
    for column, value in row.items():
        if column.startswith("m.") and column[2:] not in ("completed", "peak_arm_displacement_m"):
            assert printed[column] == value or (pd.isna(value) and printed[column] is None), column


@pytest.mark.slow
@pytest.mark.parametrize("executor", [["--workers", "2"], ["--ray", "local", "--workers", "2"]],
                         ids=["processes", "ray"])
def test_every_executor_gives_the_same_rows(tmp_path, short_serial, executor):
    out = tmp_path / "out"
    cli.main([str(_spec(tmp_path, SHORT)), "--out", str(out), "--no-progress", *executor])
    pd.testing.assert_frame_equal(_metrics(pd.read_parquet(out / "results.parquet")),
                                  _metrics(pd.read_parquet(short_serial / "results.parquet")))


def _journal_lines(path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


@pytest.mark.slow
def test_an_interrupted_campaign_resumes_without_flying_a_finished_run_again(tmp_path):
    spec = _spec(tmp_path, SMALL.replace("seeds = [1, 2]", "seeds = [1, 2, 3]"))
    out = tmp_path / "out"
    command = [sys.executable, "-m", "slidequad_campaign.cli", str(spec), "--out", str(out), "--workers", "1",
               "--no-progress"]
    campaign = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 240
        while len(_journal_lines(out / "runs.jsonl")) < 2 and time.monotonic() < deadline:
            assert campaign.poll() is None, campaign.stdout.read()
            time.sleep(0.1)
        campaign.send_signal(signal.SIGTERM)  # as a cancelled CI job; Ctrl-C takes the same path
        output, _ = campaign.communicate(timeout=120)
    finally:
        if campaign.poll() is None:
            campaign.kill()
            campaign.wait()
    assert campaign.returncode == 130, output
    assert "run the same command again to resume" in output
    before = _journal_lines(out / "runs.jsonl")
    assert 2 <= len(before) < 6
    assert len(pd.read_parquet(out / "results.parquet")) == len(before)  # the table of what is done
    with (out / "runs.jsonl").open("a") as journal:
        journal.write('{"run_id": "torn by a ki')  # a kill mid-write leaves a partial line
    resumed = subprocess.run(command, capture_output=True, text=True, timeout=240)
    assert resumed.returncode == 0, resumed.stderr
    assert f"6 runs, {len(before)} already done (1 torn journal line(s) skipped), {6 - len(before)} to fly" \
        in resumed.stderr
    after = Journal(out / "runs.jsonl")
    rows = after.rows()
    assert after.torn_lines == 1
    assert len(rows) == 6 and all(row["status"] == "ok" for row in rows.values())
    ids = [r["run_id"] for r in _rows_skipping_torn(out / "runs.jsonl")]
    assert len(ids) == len(set(ids)) == 6  # nothing flown twice
    assert set(pd.read_parquet(out / "results.parquet")["run_id"]) == {run.run_id for run in load_campaign(spec).runs}


def _rows_skipping_torn(path) -> list[dict]:
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


@pytest.mark.slow
def test_a_worker_killed_mid_run_loses_no_run(tmp_path):
    runs = load_campaign(_spec(tmp_path, SHORT)).runs
    rows, killed = [], []

    def record(row: dict) -> None:
        rows.append(row)
        if not killed:  # the other worker is mid-run now: kill it
            workers = [p for p in multiprocessing.active_children() if p.is_alive()]
            assert workers
            os.kill(workers[0].pid, signal.SIGKILL)
            killed.append(workers[0].pid)

    executors.run_processes(runs, 2, record)
    assert killed
    assert sorted(r["run_id"] for r in rows) == sorted(r.run_id for r in runs)
    assert {r["status"] for r in rows} == {"ok"}


@pytest.mark.slow
def test_a_failing_run_is_recorded_with_its_error_and_the_others_go_on(tmp_path):
    """A scenario-file campaign whose first cell gives the ground station 1 s: those runs cannot
    finish (the vehicle alone takes longer to boot), the rest fly and pass."""
    from tests.campaign.scenario_files import write_scenario
    write_scenario(tmp_path)
    spec = _spec(tmp_path, """
scenario = "scenario.toml"
modes = ["combined"]
seeds = [1]
[options]
timeout_s = [1.0, 120.0]
""", name="flaky.toml")
    out = tmp_path / "out"
    assert cli.main([str(spec), "--out", str(out), "--workers", "2", "--no-progress"]) == 1
    rows = pd.read_parquet(out / "results.parquet").set_index("option.timeout_s")
    assert rows.loc[1.0, "status"] == "failed"
    assert "did not finish within 1 s" in rows.loc[1.0, "error"]
    assert pd.isna(rows.loc[1.0, "m.completed"])
    assert rows.loc[120.0, "status"] == "ok" and rows.loc[120.0, "m.completed"]
    assert rows.loc[120.0, "command"].startswith("slidequad-sitl ")
    assert set(rows["scenario"]) == {"scenario.toml"}  # as the campaign names it: the ids survive moving the tree
    assert len(Journal(out / "runs.jsonl").rows()) == 2


@pytest.mark.slow
@pytest.mark.net  # a Ray head as its own processes, joined over loopback
def test_a_ray_cluster_joined_by_its_address_gives_the_same_rows(tmp_path, short_serial):
    """`--ray HOST:PORT` against a head started here as a user starts one (`ray start --head`)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    ray_cli = Path(sys.executable).with_name("ray")
    head = subprocess.Popen([str(ray_cli), "start", "--head", "--block", f"--port={port}", "--num-cpus=2", "--node-ip-address=127.0.0.1",
                             "--include-dashboard=false", "--disable-usage-stats"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        out = tmp_path / "out"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # until the head's GCS accepts connections
            assert head.poll() is None, "ray start --head exited"
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
                break
            except OSError:
                time.sleep(0.2)
        cli.main([str(_spec(tmp_path, SHORT)), "--out", str(out), "--no-progress", "--ray", f"127.0.0.1:{port}"])
        pd.testing.assert_frame_equal(_metrics(pd.read_parquet(out / "results.parquet")),
                                      _metrics(pd.read_parquet(short_serial / "results.parquet")))
    finally:
        os.killpg(head.pid, signal.SIGTERM)  # --block: the head takes its raylet and GCS down with it
        try:
            head.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
            head.wait()


@pytest.mark.slow
def test_the_report_command_summarises_the_campaign_and_refuses_a_bad_path(serial_results, tmp_path, capsys):
    assert cli.main(["report", str(serial_results), "--out", str(tmp_path / "report")]) == 0
    printed = capsys.readouterr().out
    assert "4 runs in 2 cells" in printed and "Paired with `conventional`" in printed
    assert (tmp_path / "report" / "summary.md").read_text() in printed
    assert {p.name for p in (tmp_path / "report").glob("*.png")} >= {"tracking_error_rms_m.png",
                                                                      "paired_cross_track_max_m.png"}
    assert cli.main(["report", str(tmp_path / "nowhere")]) == 2
    assert "no such results directory or file" in capsys.readouterr().err
    assert cli.main(["report", str(serial_results), "--x", "param.SIM_ARM_WN"]) == 2
    assert "not a swept column" in capsys.readouterr().err


def test_a_ray_address_nothing_answers_on_is_refused_at_once(tmp_path):
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]  # closed again: nothing listens there
    with pytest.raises(SystemExit, match=f"no Ray cluster answers at 127.0.0.1:{port}"):
        cli.main([str(_spec(tmp_path)), "--out", str(tmp_path / "out"), "--ray", f"127.0.0.1:{port}", "--no-progress"])
