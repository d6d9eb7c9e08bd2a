"""Suite-wide set-up: the flight kernels are made ready once, before any test worker starts.

In a fresh clone numba has not compiled them yet. Done here, in the controlling process, the
compilation happens once, its modules side by side (`firmware_sim.kernels`); otherwise every test
worker, and every vehicle process an end-to-end test starts, would compile them on its own.
"""

from __future__ import annotations

from firmware_sim import kernels


def pytest_configure(config):
    if not hasattr(config, "workerinput"):  # the controller (or a run without workers)
        kernels.warm_up_all()
