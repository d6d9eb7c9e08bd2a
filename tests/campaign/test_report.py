"""The campaign report on synthetic results tables whose statistics are known by construction."""

from __future__ import annotations

import math
import sys

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from slidequad_campaign.report import build_report, load_results, write_report

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
WN_VALUES = (2.0, 20.0, 200.0)


def _row(mode: str, seed: int, wn: float, error_m: float, completed: bool) -> dict:
    return {"run_id": f"{mode}-{wn}-{seed}", "status": "ok", "error": None, "scenario": "paper:figure8",
            "mode": mode, "seed": seed, "param.SIM_ARM_WN": wn, "param.SIM_MASS_KG": 1.2, "option.laps": 2,
            "m.tracking_error_rms_m": error_m, "m.transient_peak_error_m": 2 * error_m,
            "m.cross_track_max_m": 1.5 * error_m, "m.peak_arm_displacement_m": 0.0 if mode == "conventional" else 0.08,
            "m.completed": completed, "command": "slidequad-paper ...", "wall_s": 1.0, "host": "test"}


def _sweep_table() -> pd.DataFrame:
    """2 modes x 3 values x 10 seeds. Seeds differ a lot (shared per seed), `combined` is 0.3 m better on each."""
    seed_noise = np.random.default_rng(5).normal(0.0, 0.4, 10)
    jitter = np.random.default_rng(6)
    rows = [_row(mode, seed, wn, 1.0 - 0.3 * (mode == "combined") + seed_noise[seed] + jitter.normal(0, 0.02),
                 completed=(mode == "combined" or seed % 2 == 0))
            for mode in ("conventional", "combined") for wn in WN_VALUES for seed in range(10)]
    return pd.DataFrame(rows)


def _with_failure(table: pd.DataFrame) -> pd.DataFrame:
    failed = _row("combined", 99, 20.0, 1e9, True) | {
        "status": "failed", "error": "RuntimeError: the vehicle never armed\n  traceback line"}
    return pd.concat([table, pd.DataFrame([failed])], ignore_index=True)


def _cell(table: pd.DataFrame, mode: str, wn: float) -> pd.DataFrame:
    return table[(table["mode"] == mode) & (table["param.SIM_ARM_WN"] == wn) & (table["status"] == "ok")]


def test_a_sweep_gives_one_cell_per_mode_and_value_with_the_hand_computed_statistics():
    table = _sweep_table()
    report = build_report(table)
    assert report.swept == ("param.SIM_ARM_WN",)
    assert len(report.cells) == 6
    assert set(report.cells["runs"]) == {10} and set(report.cells["failed"]) == {0}
    assert "param.SIM_MASS_KG" not in report.cells.columns  # fixed for the whole campaign
    for row in report.cells.to_dict("records"):
        values = _cell(table, row["mode"], row["param.SIM_ARM_WN"])["m.tracking_error_rms_m"].to_numpy()
        half = stats.t.ppf(0.975, 9) * values.std(ddof=1) / math.sqrt(10)
        assert row["tracking_error_rms_m.mean"] == pytest.approx(values.mean())
        assert row["tracking_error_rms_m.ci_low"] == pytest.approx(values.mean() - half)
        assert row["tracking_error_rms_m.ci_high"] == pytest.approx(values.mean() + half)
        assert row["tracking_error_rms_m.median"] == pytest.approx(np.median(values))
        assert row["tracking_error_rms_m.worst"] == values.max()


def test_completed_is_a_rate_with_its_wilson_interval_and_worst_is_the_minimum():
    cells = build_report(_sweep_table()).cells
    conventional = cells[cells["mode"] == "conventional"].iloc[0]
    assert conventional["completed.rate"] == 0.5
    assert conventional["completed.worst"] == 0.0
    assert (conventional["completed.ci_low"], conventional["completed.ci_high"]) == pytest.approx(
        stats.binomtest(5, 10).proportion_ci(method="wilson"))
    combined = cells[cells["mode"] == "combined"].iloc[0]
    assert combined["completed.rate"] == 1.0 and combined["completed.worst"] == 1.0


def test_the_better_mode_is_found_better_seed_by_seed():
    table = _sweep_table()
    paired = build_report(table).paired
    assert set(paired["mode"]) == {"combined"}
    assert len(paired) == 3 * 5  # three swept values, five metrics
    error = paired[paired["metric"] == "tracking_error_rms_m"]
    assert list(error["verdict"]) == ["better"] * 3
    assert list(error["pairs"]) == [10] * 3
    assert list(error["share_better"]) == [1.0] * 3
    for row in error.to_dict("records"):
        wn = row["param.SIM_ARM_WN"]
        mode = _cell(table, "combined", wn).set_index("seed")["m.tracking_error_rms_m"]
        base = _cell(table, "conventional", wn).set_index("seed")["m.tracking_error_rms_m"]
        assert row["mean_difference"] == pytest.approx((mode - base).mean())
        assert row["ci_high"] < 0
    arms = paired[paired["metric"] == "peak_arm_displacement_m"]
    assert list(arms["verdict"]) == ["higher"] * 3  # the arms move, the baseline's do not: neither good nor bad
    completed = paired[paired["metric"] == "completed"]
    assert list(completed["verdict"]) == ["better"] * 3  # higher is better: 10/10 against 5/10
    assert list(completed["share_better"]) == [0.5] * 3


def test_the_unpaired_intervals_overlap_where_the_paired_one_is_clear():
    """The seeds' spread hides the 0.3 m gain between the cells; pairing by seed removes it."""
    report = build_report(_sweep_table())
    cells = report.cells[report.cells["param.SIM_ARM_WN"] == 20.0].set_index("mode")
    assert cells.loc["combined", "tracking_error_rms_m.ci_high"] > cells.loc["conventional",
                                                                             "tracking_error_rms_m.ci_low"]


def test_shuffling_the_rows_changes_nothing():
    table = _with_failure(_sweep_table())
    report = build_report(table)
    shuffled = build_report(table.sample(frac=1.0, random_state=7).reset_index(drop=True))
    pd.testing.assert_frame_equal(report.cells, shuffled.cells)
    pd.testing.assert_frame_equal(report.paired, shuffled.paired)


def test_failed_runs_are_counted_but_left_out_of_the_statistics():
    table = _with_failure(_sweep_table())
    report = build_report(table)
    cell = report.cells[(report.cells["mode"] == "combined") & (report.cells["param.SIM_ARM_WN"] == 20.0)].iloc[0]
    assert (cell["runs"], cell["failed"]) == (11, 1)
    assert cell["tracking_error_rms_m.worst"] < 10  # not the failed run's 1e9
    assert cell["completed.n"] == 10
    text = report.markdown()
    assert "1 of 61 runs failed" in text
    assert "`RuntimeError: the vehicle never armed` (1 run)" in text
    assert "traceback line" not in text


def test_the_markdown_carries_the_numbers_units_and_verdicts():
    report = build_report(_sweep_table())
    text = report.markdown()
    cell = report.cells.iloc[0]
    expected = (f"{cell['tracking_error_rms_m.mean']:.3g} [{cell['tracking_error_rms_m.ci_low']:.3g}, "
                f"{cell['tracking_error_rms_m.ci_high']:.3g}] ({cell['tracking_error_rms_m.median']:.3g}, "
                f"{cell['tracking_error_rms_m.worst']:.3g})")
    assert expected in text
    assert "tracking_error_rms_m [m]" in text and "completed [rate]" in text
    paired = report.paired.iloc[0]
    assert f"{paired['mean_difference']:.3g} m [{paired['ci_low']:.3g}, {paired['ci_high']:.3g}]" in text
    assert "| better |" in text and "No run failed (60 ok)." in text


def test_a_parameter_only_the_other_mode_sets_is_compared_with_the_one_baseline_cell():
    table = _sweep_table()
    table = table[(table["param.SIM_ARM_WN"] == 2.0) | (table["mode"] == "combined")].copy()
    table["param.ARM_GAIN"] = np.where(table["mode"] == "combined", table["param.SIM_ARM_WN"], np.nan)
    table = table.drop(columns="param.SIM_ARM_WN")
    error = build_report(table).paired.query("metric == 'tracking_error_rms_m'")
    assert list(error["param.ARM_GAIN"]) == list(WN_VALUES)
    assert list(error["pairs"]) == [10] * 3


def test_a_cell_without_its_baseline_has_no_pairs():
    table = _sweep_table()
    table = table[~((table["mode"] == "conventional") & (table["param.SIM_ARM_WN"] == 200.0))]
    paired = build_report(table).paired
    alone = paired[paired["param.SIM_ARM_WN"] == 200.0]
    assert set(alone["pairs"]) == {0} and set(alone["verdict"]) == {"no significant difference"}


def test_a_baseline_seed_flown_twice_in_one_cell_is_refused():
    table = _sweep_table()
    with pytest.raises(ValueError, match="repeat a seed"):
        build_report(pd.concat([table, table.iloc[[0]]], ignore_index=True))


def test_bools_come_back_from_csv_and_parquet_as_booleans(tmp_path):
    table = _with_failure(_sweep_table()).astype({"m.completed": object})
    table.loc[table["status"] == "failed", [c for c in table.columns if c.startswith("m.")]] = None
    table.to_csv(tmp_path / "results.csv", index=False)
    table.to_parquet(tmp_path / "results.parquet")
    want = table["m.completed"].astype("boolean")
    for path in (tmp_path / "results.csv", tmp_path / "results.parquet"):
        loaded = load_results(path)
        assert loaded["m.completed"].dtype == "boolean"
        pd.testing.assert_series_equal(loaded["m.completed"], want)
        assert loaded["option.laps"].dtype.kind == "i" and loaded["mode"].iloc[0] == "conventional"


def test_a_directory_prefers_parquet_and_falls_back_to_csv(tmp_path):
    table = _sweep_table()
    table.to_csv(tmp_path / "results.csv", index=False)
    assert len(load_results(tmp_path)) == 60
    table.head(6).to_parquet(tmp_path / "results.parquet")
    assert len(load_results(tmp_path)) == 6
    (tmp_path / "results.json").write_text(table.to_json())
    with pytest.raises(ValueError, match="parquet or .csv"):
        load_results(tmp_path / "results.json")
    with pytest.raises(ValueError, match="no such results directory or file"):
        load_results(tmp_path / "elsewhere")


def _assert_pngs(paths, out_dir) -> None:
    import matplotlib.image
    names = {p.name for p in paths}
    for metric in ("tracking_error_rms_m", "transient_peak_error_m", "cross_track_max_m",
                   "peak_arm_displacement_m", "completed"):
        assert {f"{metric}.png", f"paired_{metric}.png"} <= names
    assert {"summary.md", "cells.csv", "paired.csv"} <= names
    for path in paths:
        assert path.parent == out_dir and path.stat().st_size > 0
        if path.suffix == ".png":
            assert path.read_bytes()[:8] == PNG_SIGNATURE
            assert path.stat().st_size > 10_000
            height, width, _ = matplotlib.image.imread(path).shape
            assert height > 300 and width > 500


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["csv", "parquet"])
def test_write_report_writes_the_tables_and_figures_of_a_sweep(tmp_path, kind):
    table = _with_failure(_sweep_table())
    path = tmp_path / f"results.{kind}"
    if kind == "csv":
        table.to_csv(path, index=False)
    else:
        table.to_parquet(path)
    paths = write_report(path)
    _assert_pngs(paths, tmp_path / "report")
    assert len(pd.read_csv(tmp_path / "report" / "cells.csv")) == 6
    assert "better" in set(pd.read_csv(tmp_path / "report" / "paired.csv")["verdict"])
    assert (tmp_path / "report" / "summary.md").read_text() == build_report(load_results(path)).markdown()


@pytest.mark.slow
def test_write_report_without_a_sweep_draws_each_cell_and_its_runs(tmp_path):
    table = _sweep_table()
    table[table["param.SIM_ARM_WN"] == 20.0].to_csv(tmp_path / "results.csv", index=False)
    out = tmp_path / "elsewhere"
    paths = write_report(tmp_path, out)
    _assert_pngs(paths, out)
    assert len(pd.read_csv(out / "cells.csv")) == 2


def test_without_matplotlib_the_tables_are_written_and_the_figures_refused_clearly(tmp_path, monkeypatch):
    _sweep_table().to_csv(tmp_path / "results.csv", index=False)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib now raises ImportError
    with pytest.raises(SystemExit, match=r"need matplotlib: pip install 'slidequad\[campaign\]'"):
        write_report(tmp_path)
    assert {p.name for p in (tmp_path / "report").iterdir()} == {"summary.md", "cells.csv", "paired.csv"}


def test_a_diverged_cell_puts_the_y_axis_on_symlog_so_the_others_stay_readable():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from slidequad_campaign.report_plots import _symlog_when_spread
    fig, (near, spread) = plt.subplots(1, 2)
    _symlog_when_spread(near, np.array([[0.004, 0.003, 0.005], [0.05, 0.04, 0.06]]))
    _symlog_when_spread(spread, np.array([[0.004, 0.003, 0.005], [0.005, 0.004, 0.006], [14.0, 10.0, 18.0]]))
    assert near.get_yscale() == "linear" and spread.get_yscale() == "symlog"
    plt.close(fig)
