"""One campaign run, start to row: fly it, flatten its metrics, and never raise.

`execute` is what every executor calls, in a worker process or on a Ray node: it takes a `Run` and
returns its results-table row (docs/campaigns.md, "The results table"). A run that fails (an
exception anywhere in the flight or the client) is a row too, with status "failed" and the error,
so one bad run never stops a campaign.
"""

from __future__ import annotations

import socket
import tempfile
import time
import traceback
from pathlib import Path

from slidequad_campaign.spec import PAPER_FIGURE8, PAPER_WAYPOINTS, SCENARIO_OWN_MODE, Run
from slidequad_fc.messages import ControlMode

OK, FAILED = "ok", "failed"


def flatten(metrics: dict, prefix: str = "m.") -> dict:
    """Nested metrics as flat `m.` columns: dict keys joined with ".", list items numbered from 1;
    text values (descriptions of the study) are left out, numbers and flags kept."""
    flat = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten(value, name + "."))
        elif isinstance(value, list):
            flat.update(flatten({str(i): v for i, v in enumerate(value, 1)}, name + "."))
        elif value is None or isinstance(value, (bool, int, float)):
            flat[name] = value
    return flat


def _fly(run: Run) -> tuple[dict, str]:
    if run.scenario in (PAPER_FIGURE8, PAPER_WAYPOINTS):
        from slidequad_campaign.paper_runs import run_paper
        return run_paper(run)
    from slidequad_campaign.scenario_runs import run_scenario
    options = dict(run.options)
    params = dict(run.params)
    if run.mode != SCENARIO_OWN_MODE:
        params["SQ_CTRL_MODE"] = float(ControlMode.from_name(run.mode))
    with tempfile.TemporaryDirectory(prefix="slidequad-campaign-") as work_dir:
        return run_scenario(Path(run.scenario_file), run.seed, params, options["speedup"], options["timeout_s"],
                            Path(work_dir))


def execute(run: Run) -> dict:
    """The results-table row of `run`, whatever happens in it."""
    row = run.describe()
    started = time.perf_counter()
    try:
        metrics, command = _fly(run)
        row.update(status=OK, error=None, command=command)
        row.update(flatten(metrics))
    except Exception as exc:  # a failed run is a result: recorded, and the campaign goes on
        last = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        where = f" (at {Path(last.filename).name}:{last.lineno})" if last else ""
        row.update(status=FAILED, error=f"{type(exc).__name__}: {exc}{where}", command=None)
    row.update(wall_s=round(time.perf_counter() - started, 3), host=socket.gethostname())
    return row
