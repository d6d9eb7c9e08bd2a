"""Fixtures for end-to-end tests: `slidequad-sitl` as its own process on free loopback ports, started
by the test kit's pytest plugin (slidequad_testing.plugin, the fixtures users get).

`sitl_process(args, state_dir=None)` starts a vehicle with the test's own `slidequad-sitl` link
options (the kit adds only its own listener) and returns the kit's Vehicle once it has started
(its banner out, its ports bound: a stepped vehicle says nothing on MAVLink until told)
(`.output`, `.stop()` returning the output, `.logs`, `.status_texts()`); a failing test's report
shows each vehicle's logs, last STATUSTEXTs and output. `module_sitl_process` is the same for a
vehicle a whole module shares.
"""

from __future__ import annotations

import pytest

from slidequad_testing import LinkRequest, free_port  # noqa: F401 - free_port: the e2e tests' import

# The vehicles run paced lockstep at this speed-up: faster than real time where the machine can, and
# slower, flying the same flights, where it cannot (a loaded CI runner, the other test worker).
E2E_SPEEDUP = "4"
OWN_LINKS = LinkRequest(pymavlink_port=None, mavsdk_port=None, listen_port=None)  # the test's args say where


def _starter(start):
    def sitl(args: list[str], state_dir=None):
        changes = {"state_dir": state_dir} if state_dir is not None else {}
        return start(extra_args=tuple(args), links=OWN_LINKS, until="started", **changes)
    return sitl


@pytest.fixture
def sitl_process(slidequad_start):
    """Start `slidequad-sitl` with extra args: `start(args, state_dir=None) -> Vehicle`, started; stopped afterwards."""
    return _starter(slidequad_start)


@pytest.fixture(scope="module")
def module_sitl_process(slidequad_module_start):
    """`sitl_process` for a vehicle a whole module shares (tests that reset its state between them)."""
    return _starter(slidequad_module_start)
