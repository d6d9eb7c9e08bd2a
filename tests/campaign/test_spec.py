"""The campaign file: what it expands to, and the clear errors a bad one gets before anything flies."""

from __future__ import annotations

import pytest

from slidequad_campaign.spec import CampaignError, load_campaign


def _write(tmp_path, text: str):
    path = tmp_path / "campaign.toml"
    path.write_text(text)
    return path


def test_the_cross_product_of_modes_sweeps_and_seeds_in_that_nesting(tmp_path):
    campaign = load_campaign(_write(tmp_path, """
name = "sweep"
scenario = "paper:figure8"
modes = ["conventional", "combined"]
seeds = { first = 5, count = 3 }
[options]
noise_deg = [1.0, 2.0]
[params]
SIM_ARM_WN = [15, 30]
SIM_ARM_ZETA = 0.8
"""))
    runs = campaign.runs
    assert len(runs) == 2 * 2 * 2 * 3
    assert [r.seed for r in runs[:3]] == [5, 6, 7]  # seeds innermost: a cell's runs sit together
    assert {r.mode for r in runs[:12]} == {"conventional"}
    assert {dict(r.params)["SIM_ARM_WN"] for r in runs} == {15.0, 30.0}
    assert {dict(r.params)["SIM_ARM_ZETA"] for r in runs} == {0.8}
    assert {dict(r.options)["noise_deg"] for r in runs} == {1.0, 2.0}
    assert {dict(r.options)["laps"] for r in runs} == {2}  # defaults filled in
    assert len({r.run_id for r in runs}) == len(runs)


def test_a_run_id_depends_on_what_decides_the_flight_only(tmp_path):
    base = 'scenario = "paper:waypoints"\nmodes = ["combined"]\nseeds = [1, 2]\n'
    first = load_campaign(_write(tmp_path, 'name = "a"\n' + base)).runs
    renamed = load_campaign(_write(tmp_path, 'name = "b"\ndescription = "same runs"\n' + base)).runs
    assert [r.run_id for r in first] == [r.run_id for r in renamed]
    swept = load_campaign(_write(tmp_path, base + "[params]\nSIM_ARM_WN = [15.0, 20.0]\n")).runs
    ids = {r.run_id for r in first}
    assert [r.run_id in ids for r in swept] == [False] * 4  # a parameter set differently is a new run


def test_modes_default_to_all_three_and_faults_become_options(tmp_path):
    campaign = load_campaign(_write(tmp_path, """
scenario = "paper:waypoints"
seeds = [3]
[fault]
at_s = 5.0
params = { SIM_MOT_FAIL = 2, SIM_MOT_LOSS = [0.1, 0.2] }
"""))
    assert [r.mode for r in campaign.runs] == ["conventional"] * 2 + ["arm_only"] * 2 + ["combined"] * 2
    row = campaign.runs[1].describe()
    assert row["option.fault_at_s"] == 5.0
    assert row["option.fault.SIM_MOT_FAIL"] == 2.0 and row["option.fault.SIM_MOT_LOSS"] == 0.2
    assert campaign.name == "campaign"


@pytest.mark.parametrize("body, says", [
    ('scenario = "paper:figure8"\nseeds = [1]\nmodez = ["combined"]', "unknown key(s) modez"),
    ('scenario = "paper:figure9"\nseeds = [1]', "no paper study 'paper:figure9'"),
    ('seeds = [1]', "'scenario' is required"),
    ('scenario = "paper:figure8"', "'seeds' is required"),
    ('scenario = "paper:figure8"\nseeds = [1, 1]', "a seed is listed twice"),
    ('scenario = "paper:figure8"\nseeds = { first = 1, count = 0 }', "count = N >= 1"),
    ('scenario = "paper:figure8"\nseeds = [1]\nmodes = ["sideways"]', "expected a list of conventional"),
    ('scenario = "paper:figure8"\nseeds = [1]\n[params]\nSIM_ARM_WM = 3', "SIM_ARM_WM: no such parameter"),
    ('scenario = "paper:figure8"\nseeds = [1]\n[params]\nSIM_ARM_WN = [15, 500]', "SIM_ARM_WN: 500 outside [1, 200]"),
    ('scenario = "paper:figure8"\nseeds = [1]\n[params]\nSIM_ARM_WN = []', "an empty list sweeps nothing"),
    ('scenario = "paper:figure8"\nseeds = [1]\n[params]\nSIM_ARM_WN = "fast"', "expected a finite number"),
    ('scenario = "paper:figure8"\nseeds = [1]\n[options]\nfeed = "radar"', "expected one of truth, ekf"),
    ('scenario = "paper:figure8"\nseeds = [1]\n[options]\nlaps = 0', "whole number of laps"),
    ('scenario = "paper:figure8"\nseeds = [1]\n[options]\nwaypoint_timeout_s = 3', "unknown key(s) waypoint_timeout_s"),
    ('scenario = "paper:figure8"\nseeds = [1]\n[fault]\nat_s = 1\nparams = {SIM_MOT_FAIL = 1}',
     "faults are injected in paper:waypoints runs only"),
    ('scenario = "paper:waypoints"\nseeds = [1]\n[fault]\nparams = {SIM_MOT_FAIL = 1}', "both at_s"),
    ('scenario = "missing.toml"\nseeds = [1]', "missing.toml"),
    ('scenario = "paper:figure8"\nseeds = [1\n', "not valid TOML"),
])
def test_a_bad_campaign_file_is_refused_with_the_file_and_key_named(tmp_path, body, says):
    path = _write(tmp_path, body)
    with pytest.raises(CampaignError) as refused:
        load_campaign(path)
    assert str(path) in str(refused.value)
    assert says in str(refused.value)
