"""The campaign report's figures as PNG files (needs matplotlib, in the `campaign` extra).

`<metric>.png`: each cell's mean (rate for completed) with its interval, against the first swept column, one line
per mode and per value of the other swept columns; with nothing swept, one point per cell with its runs as dots.
`paired_<metric>.png`: mode - baseline, seed by seed, drawn the same way around a line at 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from slidequad_campaign.report import COMPLETED, LEVEL, Report, centre, short_name, unit


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise SystemExit("the report's figures need matplotlib: pip install 'slidequad[campaign]' "
                         "(summary.md, cells.csv and paired.csv are written already)") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def write_plots(report: Report, out_dir: Path) -> list[Path]:
    plt = _pyplot()
    paths = []
    for metric in report.metrics:
        name = short_name(metric)
        paths.append(_save(plt, _metric_figure(plt, report, metric), out_dir / f"{name}.png"))
        if len(report.paired):
            paths.append(_save(plt, _paired_figure(plt, report, metric), out_dir / f"paired_{name}.png"))
    return paths


def _metric_figure(plt, report: Report, metric: str):
    name, middle = short_name(metric), centre(metric)
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    columns = (f"{name}.{middle}", f"{name}.ci_low", f"{name}.ci_high")
    if report.swept:
        _against_sweep(ax, report.cells, report.swept[0], report.keys, *columns)
        ax.set_title(f"{name}: {middle} and {LEVEL:.0%} interval per cell vs {report.swept[0]}")
    else:
        _per_cell(ax, report.cells, *columns, report.runs, metric)
        ax.set_title(f"{name}: {middle} and {LEVEL:.0%} interval per cell (dots: single runs)")
    ax.set_ylabel(f"{name} [{unit(metric)}]")
    return fig


def _paired_figure(plt, report: Report, metric: str):
    name = short_name(metric)
    rows = report.paired[report.paired["metric"] == name]
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    ax.axhline(0.0, color="black", lw=0.8)
    columns = ("mean_difference", "ci_low", "ci_high")
    if report.swept:
        _against_sweep(ax, rows, report.swept[0], report.keys, *columns)
    else:
        _per_cell(ax, rows, *columns, report.pairs[report.pairs["metric"] == metric], "difference")
    better = "above" if metric == COMPLETED else "below"
    ax.set_title(f"{name}: mode - {report.baseline} on the same seeds\n"
                 f"mean and {LEVEL:.0%} interval ({better} 0: mode better)", fontsize="medium")
    ax.set_ylabel(f"difference in {name} [{unit(metric)}]")
    return fig


def _series(frame: pd.DataFrame, columns: list[str]):
    """(label, rows) per line: one per mode and per value of the other columns that vary in `frame`."""
    varying = [c for c in columns if c == "mode" or frame[c].nunique(dropna=False) > 1]
    for key, rows in frame.groupby(varying, dropna=False, sort=True):
        yield ", ".join(str(v) if c in ("scenario", "mode") else f"{c.split('.', 1)[1]}={v}"
                        for c, v in zip(varying, key)), rows


def _error_bars(y: np.ndarray, low, high) -> np.ndarray:
    return np.nan_to_num(np.vstack([y - np.asarray(low, dtype=float), np.asarray(high, dtype=float) - y]))


def _against_sweep(ax, frame: pd.DataFrame, x: str, keys: list[str], y: str, low: str, high: str) -> None:
    numeric = pd.api.types.is_numeric_dtype(frame[x])
    categories = sorted(frame[x].dropna().unique(), key=str)
    values = frame[x].dropna().to_numpy(float) if numeric else np.arange(len(categories), dtype=float)
    log = numeric and values.size > 0 and values.min() > 0 and values.max() > 10 * values.min()
    lines = list(_series(frame, [k for k in keys if k != x]))
    for j, (label, rows) in enumerate(lines):
        rows = rows.sort_values(x)
        xs = rows[x].to_numpy(float) if numeric else rows[x].map({c: i for i, c in enumerate(categories)})
        ys = rows[y].to_numpy(float)
        ax.errorbar(_dodge(np.asarray(xs, dtype=float), values, log, j, len(lines)), ys,
                    yerr=_error_bars(ys, rows[low], rows[high]), marker="o", capsize=3, label=label)
    if log:
        ax.set_xscale("log")
    _symlog_when_spread(ax, frame[[y, low, high]].to_numpy(float))
    if not numeric:
        ax.set_xticks(range(len(categories)), [str(c) for c in categories])
    ax.set_xlabel(x)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")


SPREAD_FOR_SYMLOG = 100.0


def _symlog_when_spread(ax, values: np.ndarray) -> None:
    """A few cells far off the others (a configuration that diverged) would flatten every other line
    to zero on a linear axis: past a spread of SPREAD_FOR_SYMLOG, the y axis is linear near 0 and
    logarithmic beyond, so both stay readable."""
    magnitudes = np.abs(values[np.isfinite(values)])
    magnitudes = magnitudes[magnitudes > 0]
    if magnitudes.size and magnitudes.max() > SPREAD_FOR_SYMLOG * np.median(magnitudes):
        ax.set_yscale("symlog", linthresh=float(np.median(magnitudes)))


def _dodge(xs: np.ndarray, values: np.ndarray, log: bool, line: int, lines: int) -> np.ndarray:
    """Shift each line a little sideways so that intervals at the same x do not hide each other."""
    step = 0.012 * (line - (lines - 1) / 2)
    if log:
        return xs * (values.max() / values.min()) ** step
    return xs + step * (np.ptp(values) or 1.0)


def _per_cell(ax, summary: pd.DataFrame, y: str, low: str, high: str, dots: pd.DataFrame, column: str) -> None:
    """Nothing swept: a cell is a scenario and a mode; its point, interval and every run (jittered dots)."""
    jitter = np.random.default_rng(0)
    labels = []
    for i, (label, rows) in enumerate(_series(summary, ["scenario", "mode"])):
        row = rows.iloc[0]
        mine = dots[(dots["scenario"] == row["scenario"]) & (dots["mode"] == row["mode"])][column].dropna()
        ax.scatter(i + jitter.uniform(-0.15, 0.15, len(mine)), mine, s=12, alpha=0.3, color="grey")
        ys = np.array([row[y]], dtype=float)
        ax.errorbar([i], ys, yerr=_error_bars(ys, [row[low]], [row[high]]), marker="o", capsize=5, color="C0")
        labels.append(label)
    ax.set_xticks(range(len(labels)), labels)
    ax.set_xlim(-0.6, len(labels) - 0.4)
    ax.grid(True, axis="y", alpha=0.3)


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
