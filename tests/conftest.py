"""Suite-wide set-up: the flight kernels are made ready once, before any test worker starts.

In a fresh clone numba has not compiled them yet. Done here, in the controlling process, the
compilation happens once, its units side by side (`firmware_sim.kernels`); otherwise every test
worker, and every vehicle process an end-to-end test starts, would compile them on its own.
"""

from __future__ import annotations

import os

# pymavlink's mavutil picks its dialect's protocol version once, when first imported: whichever
# test module imports it first (pymavlink.mavftp, MAVProxy's modules) must find MAVLink 2 chosen,
# as the ground station's own modules choose it, or later modules of the same worker get MAVLink 1
os.environ.setdefault("MAVLINK20", "1")

from firmware_sim import kernels  # noqa: E402


def pytest_configure(config):
    if not hasattr(config, "workerinput"):  # the controller (or a run without workers)
        kernels.warm_up_all()
