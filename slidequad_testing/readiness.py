"""When a vehicle is ready for a test: heard (HEARTBEAT), home set (HOME_POSITION) and armable (the
pre-arm bit in SYS_STATUS's health field), each vehicle of a swarm; and the error that says which
of these never came, with the vehicle's last STATUSTEXTs and the tail of its output.

Home comes with the first good GPS fix and the estimate's convergence; a vehicle without GPS (or
a failed receiver, SIM_GPS_FAIL=1) never sets it, so never gets ready.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from slidequad_testing.watch import StatusText, SystemSeen

# in the order a vehicle reaches them; "started": its banner is out, its ports are bound (a stepped
# vehicle says nothing on MAVLink until its test moves its time)
STAGES = ("started", "heartbeat", "home", "armable")
POLL_S = 0.1
TAIL_LINES = 30


class VehicleNotReady(TimeoutError):
    """Some vehicle did not reach a stage in time (or exited); the message says which and shows why."""

    def __init__(self, message: str, missing: dict[int, list[str]], status_texts: list[StatusText], output_tail: str):
        self.missing, self.status_texts, self.output_tail = missing, status_texts, output_tail
        super().__init__(message)


def missing_stages(seen: SystemSeen, until: str) -> list[str]:
    """The stages up to `until` that `seen` has not reached."""
    reached = {"started": True, "heartbeat": seen.heartbeat is not None, "home": seen.home is not None,
               "armable": seen.armable}
    return [stage for stage in STAGES[:STAGES.index(until) + 1] if not reached[stage]]


def wait_ready(system_ids: list[int], seen_of: Callable[[int], SystemSeen], running: Callable[[], bool],
               texts: Callable[[], list[StatusText]], output_tail: Callable[[int], str], timeout_s: float,
               until: str = "armable", where: str = "") -> None:
    """Until every vehicle of `system_ids` has reached `until` (a stage of STAGES); raises VehicleNotReady."""
    if until not in STAGES:
        raise ValueError(f"until {until!r}: one of {', '.join(STAGES)}")
    deadline = time.monotonic() + timeout_s
    while True:
        missing = {sid: m for sid in system_ids if (m := missing_stages(seen_of(sid), until))}
        if not missing:
            return
        exited = not running()
        if exited or time.monotonic() > deadline:
            why = "the vehicle process exited" if exited else f"not within {timeout_s:g} s"
            raise _not_ready(missing, why, texts(), output_tail(TAIL_LINES), where)
        time.sleep(POLL_S)


def _not_ready(missing: dict[int, list[str]], why: str, texts: list[StatusText], tail: str, where: str):
    lacks = "; ".join(f"sysid {sid}: no {', no '.join(_explain(stage) for stage in stages)}"
                      for sid, stages in missing.items())
    shown = "\n".join(f"  {text}" for text in texts[-15:]) or "  (none heard)"
    return VehicleNotReady(f"vehicle not ready ({why}){where}: {lacks}\n"
                           f"--- last STATUSTEXTs:\n{shown}\n--- slidequad-sitl output (tail):\n{tail}",
                           missing, texts, tail)


def _explain(stage: str) -> str:
    return {"heartbeat": "HEARTBEAT (is it running, on these ports?)",
            "home": "HOME_POSITION (home is set at the first good GPS fix)",
            "armable": "pre-arm check pass (SYS_STATUS health bit MAV_SYS_STATUS_PREARM_CHECK)"}[stage]
