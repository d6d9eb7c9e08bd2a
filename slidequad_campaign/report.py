"""The report of a campaign: per-cell statistics of the key metrics and seed-by-seed comparisons with a baseline mode.

A cell is every run sharing scenario, mode and every `param.*`/`option.*` value; its runs differ by seed only. The
swept columns are the `param.*`/`option.*` columns holding more than one value, so grouping on scenario, mode and the
swept columns gives the cells. Failed runs are counted in their cell and left out of every statistic.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from slidequad_campaign.stats import mean_interval, paired_comparison, proportion_interval

KEY_METRICS = ("m.tracking_error_rms_m", "m.transient_peak_error_m", "m.cross_track_max_m",
               "m.peak_arm_displacement_m")
COMPLETED = "m.completed"
# how far the arms moved is neither good nor bad: its paired verdict says "higher" or "lower"
NEUTRAL = ("m.peak_arm_displacement_m",)
_NEUTRAL_VERDICT = {"better": "lower", "worse": "higher"}
LEVEL = 0.95
_BOOL_TEXT = {True: True, False: False, "True": True, "False": False}


def load_results(path) -> pd.DataFrame:
    """The results table from a campaign directory (results.parquet, else results.csv) or from one such file."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such results directory or file")
    if path.is_dir():
        parquet = path / "results.parquet"
        path = parquet if parquet.exists() else path / "results.csv"
    if path.suffix == ".parquet":
        table = pd.read_parquet(path)
    elif path.suffix == ".csv":
        table = pd.read_csv(path)
    else:
        raise ValueError(f"{path}: a results table is a .parquet or .csv file, or a directory holding one")
    return _with_booleans(table)


def _with_booleans(table: pd.DataFrame) -> pd.DataFrame:
    """A bool column with gaps (failed runs) comes back from CSV or Parquet as objects: make it nullable boolean."""
    table = table.copy()
    for column in table.columns[table.dtypes == object]:
        present = table[column].dropna()
        if len(present) and all(_is_bool(v) for v in present):
            table[column] = table[column].map(_BOOL_TEXT, na_action="ignore").astype("boolean")
    return table


def _is_bool(value) -> bool:
    return isinstance(value, (bool, np.bool_)) or value in ("True", "False")


def short_name(metric: str) -> str:
    return metric.removeprefix("m.")


def unit(metric: str) -> str:
    """The unit the name ends with (`_m`, `_deg`); `completed` is a rate (share of runs)."""
    return "rate" if metric == COMPLETED else metric.rsplit("_", 1)[-1]


def centre(metric: str) -> str:
    """The cells column holding the point estimate: the rate for `completed`, the mean otherwise."""
    return "rate" if metric == COMPLETED else "mean"


@dataclass(frozen=True)
class Report:
    """`runs`: one row per run (keys, seed, status, error, metrics as floats, NaN in failed runs); `cells`: one
    row per cell; `pairs`: one row per non-baseline run, metric and matching baseline seed; `paired`: one row per
    non-baseline cell and metric."""

    baseline: str
    swept: tuple[str, ...]
    metrics: tuple[str, ...]
    runs: pd.DataFrame
    cells: pd.DataFrame
    pairs: pd.DataFrame
    paired: pd.DataFrame

    @property
    def keys(self) -> list[str]:
        return ["scenario", "mode", *self.swept]

    def markdown(self) -> str:
        """The summary a reader opens first: the cells, the paired comparisons and what failed."""
        return "\n".join([
            "# Campaign report", "",
            f"{len(self.runs)} runs in {len(self.cells)} cells; baseline mode `{self.baseline}`; "
            f"swept: {', '.join(self.swept) or 'nothing'}.", "",
            *self._failures(), "",
            "## Cells", "",
            f"Each metric: mean [{LEVEL:.0%} t interval of the mean] (median, worst run); completed: rate "
            f"[{LEVEL:.0%} Wilson interval] (runs completed / runs).", "",
            *_table(self._cell_header(), [self._cell_row(row) for row in self.cells.to_dict("records")]), "",
            f"## Paired with `{self.baseline}`, seed by seed", "",
            f"difference = mode - {self.baseline} over the seeds both flew; the verdict says better or worse when "
            f"the {LEVEL:.0%} interval of the mean difference excludes 0 (lower is better, except completed).", "",
            *_table([*self.keys, "metric", "pairs", "mean difference [CI]", "t-test p", "Wilcoxon p",
                     "seeds better", "verdict"],
                    [self._paired_row(row) for row in self.paired.to_dict("records")]),
            "",
        ])

    def _failures(self) -> list[str]:
        failed = self.runs[self.runs["status"] != "ok"]
        if failed.empty:
            return [f"No run failed ({len(self.runs)} ok)."]
        firsts = failed["error"].map(_first_line)
        lines = [f"{len(failed)} of {len(self.runs)} runs failed (counted in their cells, left out of the "
                 "statistics):"]
        return lines + [f"- `{text}` ({count} run{'s' * (count != 1)})"
                        for text, count in firsts.value_counts(sort=False).items()]

    def _cell_header(self) -> list[str]:
        return [*self.keys, "runs", "failed", *(f"{short_name(m)} [{unit(m)}]" for m in self.metrics)]

    def _cell_row(self, row: dict) -> list[str]:
        cells = [str(row[k]) for k in self.keys] + [str(row["runs"]), str(row["failed"])]
        for metric in self.metrics:
            name = short_name(metric)
            interval = f"[{_num(row[name + '.ci_low'])}, {_num(row[name + '.ci_high'])}]"
            if metric == COMPLETED:
                cells.append(f"{_num(row[name + '.rate'])} {interval} "
                             f"({row[name + '.successes']}/{row[name + '.n']})")
            else:
                cells.append(f"{_num(row[name + '.mean'])} {interval} "
                             f"({_num(row[name + '.median'])}, {_num(row[name + '.worst'])})")
        return cells

    def _paired_row(self, row: dict) -> list[str]:
        metric_unit = unit("m." + row["metric"])
        return [*(str(row[k]) for k in self.keys), row["metric"], str(row["pairs"]),
                f"{_num(row['mean_difference'])} {metric_unit} [{_num(row['ci_low'])}, {_num(row['ci_high'])}]",
                _num(row["t_p"], 2), _num(row["wilcoxon_p"], 2),
                "–" if pd.isna(row["share_better"]) else f"{row['share_better']:.0%}", row["verdict"]]


def _num(value, digits: int = 3) -> str:
    return "–" if pd.isna(value) else f"{value:.{digits}g}"


def _first_line(error) -> str:
    text = "" if pd.isna(error) else str(error).strip()
    return text.splitlines()[0] if text else "(no error text)"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows] if rows else lines + ["| (none) |"]


def build_report(table: pd.DataFrame, baseline: str = "conventional", x: str | None = None) -> Report:
    """`x`: the swept column the figures put on their x axis (default: the first swept column)."""
    swept = tuple(c for c in table.columns
                  if c.startswith(("param.", "option.")) and table[c].nunique(dropna=False) > 1)
    if x is not None:
        if x not in swept:
            raise ValueError(f"--x {x}: not a swept column (swept: {', '.join(swept) or 'none'})")
        swept = (x, *(c for c in swept if c != x))
    metrics = tuple(m for m in (*KEY_METRICS, COMPLETED) if m in table.columns)
    if not metrics:
        raise ValueError(f"no key metric in the results table (expected some of {(*KEY_METRICS, COMPLETED)})")
    keys = ["scenario", "mode", *swept]
    runs = table[[*keys, "seed", "status"]].copy()
    runs["error"] = table["error"]
    failed = runs["status"] != "ok"
    for metric in metrics:
        runs[metric] = table[metric].astype(float).mask(failed)
    pairs = _pairs(runs, keys, metrics, baseline)
    return Report(baseline, swept, metrics, runs, _cells(runs, keys, metrics), pairs,
                  _paired(pairs, keys, metrics))


def _cells(runs: pd.DataFrame, keys: list[str], metrics) -> pd.DataFrame:
    rows = []
    for key, cell in runs.groupby(keys, dropna=False, sort=True):
        row = dict(zip(keys, key), runs=len(cell), failed=int((cell["status"] != "ok").sum()))
        for metric in metrics:
            values = cell[metric].dropna().to_numpy()
            name = short_name(metric)
            if metric == COMPLETED:
                rate, low, high = proportion_interval(values.sum(), values.size, LEVEL)
                worst = values.min() if values.size else np.nan
                row.update({f"{name}.rate": rate, f"{name}.ci_low": low, f"{name}.ci_high": high,
                            f"{name}.worst": worst, f"{name}.successes": int(values.sum()),
                            f"{name}.n": values.size})
            else:
                mean, low, high = mean_interval(values, LEVEL)
                row.update({f"{name}.mean": mean, f"{name}.median": np.median(values) if values.size else np.nan,
                            f"{name}.ci_low": low, f"{name}.ci_high": high,
                            f"{name}.worst": values.max() if values.size else np.nan})
        rows.append(row)
    return pd.DataFrame(rows)


def _pairs(runs: pd.DataFrame, keys: list[str], metrics, baseline: str) -> pd.DataFrame:
    """Each non-baseline run next to the baseline run of the same seed in the matching cell.

    The match is on scenario and the swept columns the baseline sets: a parameter only the other modes have (NaN in
    every baseline run) is compared against the one baseline cell.
    """
    base = runs[(runs["mode"] == baseline) & (runs["status"] == "ok")]
    match = ["scenario", *(c for c in keys[2:] if base[c].notna().any()), "seed"]
    doubles = base.duplicated(match)
    if doubles.any():
        raise ValueError(f"baseline runs repeat a seed within a cell: {base[doubles][match].to_dict('records')}")
    merged = runs[runs["mode"] != baseline].merge(base[[*match, *metrics]], on=match, how="left",
                                                  suffixes=("", ".baseline"))
    long = [merged[[*keys, "seed"]].assign(metric=metric, value=merged[metric],
                                           baseline_value=merged[f"{metric}.baseline"])
            for metric in metrics]
    pairs = pd.concat(long, ignore_index=True)
    pairs["difference"] = pairs["value"] - pairs["baseline_value"]
    return pairs


def _paired(pairs: pd.DataFrame, keys: list[str], metrics) -> pd.DataFrame:
    rows = []
    for key, cell in pairs.groupby(keys, dropna=False, sort=True):
        for metric in metrics:
            group = cell[cell["metric"] == metric]
            result = paired_comparison(group["value"], group["baseline_value"], LEVEL,
                                       higher_is_better=metric == COMPLETED)
            neutral = metric in NEUTRAL
            rows.append(dict(zip(keys, key), metric=short_name(metric), pairs=result.n,
                             mean_difference=result.mean_difference, ci_low=result.ci_low, ci_high=result.ci_high,
                             t_p=result.t_p, wilcoxon_p=result.wilcoxon_p,
                             share_better=float("nan") if neutral else result.share_a_better,
                             verdict=_NEUTRAL_VERDICT.get(result.verdict, result.verdict) if neutral
                             else result.verdict))
    return pd.DataFrame(rows, columns=[*keys, "metric", "pairs", "mean_difference", "ci_low", "ci_high", "t_p",
                                       "wilcoxon_p", "share_better", "verdict"])


def write_report(results_path, out_dir=None, baseline: str = "conventional", x: str | None = None) -> list[Path]:
    """summary.md, cells.csv, paired.csv and the figures, in `out_dir` (default: `report/` beside the results)."""
    results_path = Path(results_path)
    report = build_report(load_results(results_path), baseline, x)
    home = results_path if results_path.is_dir() else results_path.parent
    out = Path(out_dir) if out_dir is not None else home / "report"
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "summary.md", out / "cells.csv", out / "paired.csv"]
    paths[0].write_text(report.markdown())
    report.cells.to_csv(paths[1], index=False)
    report.paired.to_csv(paths[2], index=False)
    from slidequad_campaign.report_plots import write_plots  # matplotlib only here: the tables need none
    return paths + write_plots(report, out)
