"""Where a vehicle's logs are: its run directory (from its banner) and the files in it.

Each run of a vehicle writes a new directory under its log dir (by default `<state dir>/logs`):
`flight.tlog` (every MAVLink packet), `truth.csv` (ground truth beside the estimate) and the onboard
log of each arming (`*.ulg` for px4, `*.BIN` for ardupilot). The files are flushed when the vehicle
stops; while it runs they may lag by a buffer.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

BANNER = re.compile(r"^(?:\[sysid (\d+)\] )?slidequad-sitl: vehicle on the ground, .*?(?:; logs in (.+))?$", re.M)
STATE = re.compile(r"^(?:\[sysid (\d+)\] )?slidequad-sitl: MAVLink system (\d+), profile \S+; state in (.+)$", re.M)
TLOG_NAME, TRUTH_NAME = "flight.tlog", "truth.csv"
ONBOARD_PATTERNS = ("*.ulg", "*.BIN")


@dataclass(frozen=True)
class VehicleLogs:
    system_id: int
    state_dir: Path | None
    run_dir: Path | None  # None: the vehicle writes no logs (--no-log)

    @property
    def tlog(self) -> Path | None:
        return self.run_dir / TLOG_NAME if self.run_dir else None

    @property
    def truth_csv(self) -> Path | None:
        return self.run_dir / TRUTH_NAME if self.run_dir else None

    def onboard_logs(self) -> list[Path]:
        """The onboard logs written so far, in name order (their start time or number)."""
        if self.run_dir is None:
            return []
        return sorted(p for pattern in ONBOARD_PATTERNS for p in self.run_dir.glob(pattern))

    def describe(self) -> str:
        if self.run_dir is None:
            return f"sysid {self.system_id}: no logs (state in {self.state_dir})"
        onboard = ", ".join(p.name for p in self.onboard_logs()) or "none yet (one per arming)"
        return (f"sysid {self.system_id}: logs in {self.run_dir}\n"
                f"    {TLOG_NAME}, {TRUTH_NAME}; onboard: {onboard}\n    state in {self.state_dir}")


def logs_from_banner(output: str, count: int) -> dict[int, VehicleLogs] | None:
    """Each vehicle's logs once every one of the `count` vehicles has printed its banner, else None."""
    runs = {}
    for match in BANNER.finditer(output):
        runs[int(match.group(1) or 0)] = Path(match.group(2).strip()) if match.group(2) else None
    states = {int(m.group(2)): Path(m.group(3).strip()) for m in STATE.finditer(output)}
    if len(states) < count or len(runs) < count:
        return None
    if count == 1 and 0 in runs:  # a single vehicle's banner has no [sysid N] prefix
        (system_id, state_dir), = states.items()
        return {system_id: VehicleLogs(system_id, state_dir, runs[0])}
    return {sid: VehicleLogs(sid, states[sid], runs.get(sid)) for sid in sorted(states)}
