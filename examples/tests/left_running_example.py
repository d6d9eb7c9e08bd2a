"""Leaves a vehicle running on purpose (run only by name): the plugin warns at the test's teardown
and stops the vehicle at the end of the session."""

from slidequad_testing import start_vehicle


def test_starts_a_vehicle_and_forgets_it(tmp_path):
    vehicle = start_vehicle(state_dir=tmp_path / "forgotten", until="heartbeat")
    assert vehicle.running
