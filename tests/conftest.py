"""Suite-wide set-up: the flight kernels made ready once, the rooms' markers, the worker count.

In a fresh clone numba has not compiled the kernels yet. Done here, in the controlling process, the
compilation happens once, its units side by side (`firmware_sim.kernels`); otherwise every test
worker, and every vehicle process an end-to-end test starts, would compile them on its own.

Every test under tests/e2e is marked `e2e`, and `net` as well, with every test under tests/net and
tests/testing: they talk over real sockets to processes of their own (tests/net builds network
namespaces too), so
`-m "not e2e"` and `-m "not net"` leave them out whole (docs/testing_our_suite.md).
"""

from __future__ import annotations

import os

# pymavlink's mavutil picks its dialect's protocol version once, when first imported: whichever
# test module imports it first (pymavlink.mavftp, MAVProxy's modules) must find MAVLink 2 chosen,
# as the ground station's own modules choose it, or later modules of the same worker get MAVLink 1
os.environ.setdefault("MAVLINK20", "1")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from firmware_sim import kernels  # noqa: E402

TESTS = Path(__file__).resolve().parent
ROOM_MARKERS = {"e2e": ("e2e", "net"), "net": ("net",), "testing": ("net",)}


def pytest_configure(config):
    if not hasattr(config, "workerinput"):  # the controller (or a run without workers)
        kernels.warm_up_all()


@pytest.hookimpl(tryfirst=True)  # before `-m` deselects by the markers
def pytest_collection_modifyitems(config, items):
    for item in items:
        path = Path(item.path)
        if path.is_relative_to(TESTS) and len(path.relative_to(TESTS).parts) > 1:
            for marker in ROOM_MARKERS.get(path.relative_to(TESTS).parts[0], ()):
                item.add_marker(marker)


def pytest_xdist_auto_num_workers(config):
    """`-n auto`: one worker per CPU this process may run on (its affinity, which a container's or a
    CI runner's CPU set narrows), two at least: one waits on its vehicle while the other computes.
    PYTEST_XDIST_AUTO_NUM_WORKERS, as without this hook, says how many instead."""
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return int(os.environ["PYTEST_XDIST_AUTO_NUM_WORKERS"])
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return max(2, usable)
