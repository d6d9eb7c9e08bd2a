"""The results table: one row per run of the campaign, as Parquet and CSV (written by pandas).

Columns come in a fixed order: the run's identity and status, its configuration (`param.`,
`option.`), its metrics (`m.`), then how it ran (the command that reproduces it, wall time, host).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

LEADING = ("run_id", "status", "error", "scenario", "mode", "seed")
TRAILING = ("command", "wall_s", "host")


def _order(columns: list[str]) -> list[str]:
    def group(prefix: str) -> list[str]:
        return sorted(c for c in columns if c.startswith(prefix))
    metrics = [c for c in columns if c.startswith("m.")]  # in the order the studies report them
    known = [*LEADING, *group("param."), *group("option."), *metrics, *TRAILING]
    return [c for c in known if c in columns] + sorted(set(columns) - set(known))


def results_frame(rows: list[dict]) -> pd.DataFrame:
    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    frame = pd.DataFrame(rows, columns=list(columns))
    return frame[_order(list(columns))]


def write_results(rows: list[dict], out_dir: Path) -> tuple[Path, Path]:
    """results.parquet and results.csv in `out_dir`, written whole (atomically replaced)."""
    frame = results_frame(rows)
    parquet, csv = out_dir / "results.parquet", out_dir / "results.csv"
    for path, write in ((parquet, lambda p: frame.to_parquet(p, index=False)),
                        (csv, lambda p: frame.to_csv(p, index=False))):
        partial = path.with_suffix(path.suffix + ".partial")
        write(partial)
        partial.replace(path)
    return parquet, csv
