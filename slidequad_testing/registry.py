"""Every vehicle this process started and has not stopped, so none outlives it unnoticed.

The pytest plugin stops (and warns about) those still running at the session's end; outside pytest
an exit handler stops them when the interpreter exits.
"""

from __future__ import annotations

import atexit
import itertools
import sys
import threading

_lock = threading.Lock()
_running: dict[int, object] = {}   # serial -> vehicle
_started: list[tuple[int, object]] = []  # (serial, vehicle), every start, for the reports of a test
_serials = itertools.count(1)
STARTS_KEPT = 200


def add(vehicle) -> int:
    with _lock:
        serial = next(_serials)
        _running[serial] = vehicle
        _started.append((serial, vehicle))
        del _started[:-STARTS_KEPT]
        return serial


def remove(serial: int) -> None:
    with _lock:
        _running.pop(serial, None)


def running() -> list:
    with _lock:
        return list(_running.values())


def last_serial() -> int:
    with _lock:
        return _started[-1][0] if _started else 0


def started_after(serial: int) -> list:
    with _lock:
        return [vehicle for s, vehicle in _started if s > serial]


def stop_all(why: str) -> list:
    """Stop every vehicle still running; returns them (after saying so on stderr)."""
    left = running()
    for vehicle in left:
        print(f"slidequad_testing: {why}: stopping {vehicle}", file=sys.stderr, flush=True)
        try:
            vehicle.stop()
        except Exception as exc:  # noqa: BLE001 - stopping the others matters more than one failure
            print(f"slidequad_testing: {vehicle}: {exc}", file=sys.stderr, flush=True)
    return left


atexit.register(stop_all, "left running at exit")
