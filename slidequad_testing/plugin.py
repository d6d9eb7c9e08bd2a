"""The pytest plugin (entry point `slidequad`, loaded by `pip install slidequad`): vehicles as fixtures.

Fixtures (each vehicle ready before the test runs, stopped after it, logs under the test's tmp_path):
  slidequad_vehicle          one vehicle (--slidequad-profile)
  slidequad_profile_vehicle  one vehicle per profile: the test runs once each (--slidequad-profiles)
  slidequad_swarm            several vehicles in one run (count from the marker, default 3)
  slidequad_start            a factory, start(**VehicleOptions fields) -> Vehicle, for anything else
  slidequad_module_start     the same for vehicles a whole module shares
  slidequad_options          the VehicleOptions the others start from (command line and marker)

Per test, `@pytest.mark.slidequad(params={...}, home=(...), seed=3, count=2, until="home",
ready_timeout_s=30, links=LinkRequest(...))` changes what the fixtures start. A failing test's report
has a "slidequad vehicles" section: each vehicle's log paths, last STATUSTEXTs and output tail (and
the log directories as JUnit properties). A vehicle a test started itself and left running is
warned about at its teardown and stopped at the session's end.
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import fields
from typing import TYPE_CHECKING

import pytest

from slidequad_testing import registry
from slidequad_testing.links import LinkRequest
from slidequad_testing.options import DEFAULT_READY_TIMEOUT_S, PROFILES, VehicleOptions

if TYPE_CHECKING:
    from slidequad_testing.vehicle import Vehicle

DEFAULT_SWARM = 3
_SERIAL_AT_SETUP = pytest.StashKey[int]()
OPTION_FIELDS = {f.name for f in fields(VehicleOptions)}
START_FIELDS = {"links", "until", "ready_timeout_s"}


class SlidequadVehicleLeftRunning(UserWarning):
    """A test started a vehicle itself and did not stop it."""


def pytest_addoption(parser):
    group = parser.getgroup("slidequad", "slidequad vehicles for ground-station tests")
    group.addoption("--slidequad-profile", choices=PROFILES, default="px4",
                    help="autopilot the vehicle behaves as (slidequad_vehicle, slidequad_swarm; default px4)")
    group.addoption("--slidequad-profiles", default="px4,ardupilot", metavar="P1,P2",
                    help="the profiles slidequad_profile_vehicle runs a test against (default px4,ardupilot)")
    group.addoption("--slidequad-speedup", type=float, default=None, metavar="N",
                    help="simulated seconds per wall second (default 1, as PX4 SITL)")
    group.addoption("--slidequad-lockstep", action="store_true",
                    help="run the vehicles flat out, unpaced (deterministic; only for clients that follow the "
                    "vehicle's simulated time)")
    group.addoption("--slidequad-ready-timeout", type=float, default=DEFAULT_READY_TIMEOUT_S, metavar="S",
                    help=f"wall seconds from a vehicle's banner to ready (default {DEFAULT_READY_TIMEOUT_S:g})")
    group.addoption("--slidequad-qgc-port", type=int, default=None, metavar="PORT",
                    help="also send every vehicle's telemetry to this loopback port (a QGroundControl watching "
                    "the tests: 14550)")


def pytest_configure(config):
    config.addinivalue_line("markers", "slidequad(**options): what the slidequad fixtures start for this test "
                            "(VehicleOptions fields, links, until, ready_timeout_s)")
    profiles = [p.strip() for p in config.getoption("slidequad_profiles").split(",") if p.strip()]
    unknown = sorted(set(profiles) - set(PROFILES))
    if unknown or not profiles:
        raise pytest.UsageError(f"--slidequad-profiles: {', '.join(unknown) or 'none given'}; "
                                f"known: {', '.join(PROFILES)}")


def pytest_generate_tests(metafunc):
    if "slidequad_profile" in metafunc.fixturenames:
        profiles = [p.strip() for p in metafunc.config.getoption("slidequad_profiles").split(",") if p.strip()]
        metafunc.parametrize("slidequad_profile", profiles)


# ---------------------------------------------------------------------------------------- fixtures
def _marker_options(node) -> dict:
    merged = {}
    for marker in reversed(list(node.iter_markers("slidequad"))):  # the closest marker wins
        merged.update(marker.kwargs)
    unknown = set(merged) - OPTION_FIELDS - START_FIELDS
    if unknown:
        raise pytest.UsageError(f"{node.nodeid}: @pytest.mark.slidequad does not take {', '.join(sorted(unknown))}")
    return merged


def _start_settings(config, node) -> tuple[VehicleOptions, dict]:
    marked = _marker_options(node)
    lockstep = config.getoption("slidequad_lockstep")
    base = dict(profile=config.getoption("slidequad_profile"), lockstep=lockstep,
                speedup=None if lockstep else config.getoption("slidequad_speedup"))
    options = VehicleOptions(**{**base, **{k: v for k, v in marked.items() if k in OPTION_FIELDS}})
    start = {"ready_timeout_s": config.getoption("slidequad_ready_timeout"),
             "links": LinkRequest(qgc_port=config.getoption("slidequad_qgc_port")),
             **{k: v for k, v in marked.items() if k in START_FIELDS}}
    return options, start


class _Starter:
    """start(**changes) -> a started Vehicle (ready unless wait=False); stop_all() at teardown."""

    def __init__(self, options: VehicleOptions, settings: dict, new_dir):
        self.options, self.settings, self._new_dir = options, settings, new_dir
        self.vehicles: list[Vehicle] = []

    def __call__(self, wait: bool = True, **changes) -> Vehicle:
        settings = {**self.settings, **{k: changes.pop(k) for k in list(changes) if k in START_FIELDS}}
        options = self.options.with_(**changes)
        if options.state_dir is None:
            options = options.with_(state_dir=self._new_dir())
        from slidequad_testing.vehicle import Vehicle  # here: pymavlink loads only when a vehicle is asked for
        vehicle = Vehicle(options, settings["links"], settings["ready_timeout_s"], settings.get("until"))
        vehicle.owned_by_fixture = True
        self.vehicles.append(vehicle)
        return vehicle.start(wait=wait)

    def stop_all(self) -> None:
        problems = []
        for vehicle in self.vehicles:
            try:
                vehicle.stop()
            except Exception as exc:  # noqa: BLE001 - stop every one, then report
                problems.append(f"{vehicle}: {exc}")
        if problems:
            raise AssertionError("vehicles that did not stop cleanly:\n" + "\n".join(problems))


@pytest.fixture
def slidequad_options(request) -> VehicleOptions:
    return _start_settings(request.config, request.node)[0]


@pytest.fixture
def slidequad_start(request, tmp_path):
    options, settings = _start_settings(request.config, request.node)
    numbers = itertools.count()
    starter = _Starter(options, settings, lambda: tmp_path / f"vehicle{next(numbers)}")
    yield starter
    starter.stop_all()


@pytest.fixture(scope="module")
def slidequad_module_start(request, tmp_path_factory):
    options, settings = _start_settings(request.config, request.node)
    starter = _Starter(options, settings, lambda: tmp_path_factory.mktemp("vehicle"))
    yield starter
    starter.stop_all()


@pytest.fixture
def slidequad_vehicle(slidequad_start) -> Vehicle:
    return slidequad_start()


@pytest.fixture
def slidequad_profile_vehicle(slidequad_start, slidequad_profile) -> Vehicle:
    return slidequad_start(profile=slidequad_profile)


@pytest.fixture
def slidequad_swarm(slidequad_start) -> Vehicle:
    count = slidequad_start.options.count  # the marker's, else DEFAULT_SWARM
    return slidequad_start(count=count if count > 1 else DEFAULT_SWARM)


# ------------------------------------------------------------------------------------------ hooks
@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    item.stash[_SERIAL_AT_SETUP] = registry.last_serial()


def _vehicles_of(item) -> list[Vehicle]:
    """The vehicles this test could see: started since its setup, or still running (a module's)."""
    since = registry.started_after(item.stash.get(_SERIAL_AT_SETUP, 0))
    return list(dict.fromkeys(since + registry.running()))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if not report.failed:
        return
    vehicles = _vehicles_of(item)
    if vehicles:
        report.sections.append(("slidequad vehicles", "\n\n".join(v.describe() for v in vehicles)))
        for vehicle in vehicles:  # JUnit XML writes the teardown report's, copied from the item's
            for member in vehicle.members:
                item.user_properties.append((f"slidequad_logs_sysid{member.system_id}", str(member.logs.run_dir)))


@pytest.hookimpl(trylast=True)
def pytest_runtest_teardown(item):
    for vehicle in registry.started_after(item.stash.get(_SERIAL_AT_SETUP, 0)):
        if vehicle.running and not getattr(vehicle, "owned_by_fixture", False):
            warnings.warn(SlidequadVehicleLeftRunning(
                f"{item.nodeid} left {vehicle} running (state in {vehicle.state_dir}); it is stopped at the end "
                "of the session: stop it (`with Vehicle(...)`, vehicle.stop()) or use a slidequad fixture"))


def pytest_sessionfinish(session):
    left = registry.stop_all("left running at the end of the test session")
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if left and reporter is not None:
        for vehicle in left:
            reporter.write_line(f"slidequad: stopped {vehicle}, left running by a test (state in {vehicle.state_dir})",
                                yellow=True)
