"""A MAVSDK app's test: take off, hold, land, with the vehicle started by `async with Vehicle(...)`
(the kit's async context manager) inside the app's own event loop."""

import asyncio

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from slidequad_testing import Vehicle, VehicleOptions

TAKEOFF_ALT_M = 2.5


async def _first(generator, done, timeout_s: float):
    """The first value of a MAVSDK subscription for which `done(value)`, within `timeout_s`."""
    async def scan():
        async for value in generator:
            if done(value):
                return value
    try:
        return await asyncio.wait_for(scan(), timeout_s)
    finally:
        await generator.aclose()


async def _fly(url: str) -> tuple[float, bool]:
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(timeout_s=30)
        assert system is not None, f"no autopilot on {url}"
        telemetry, action = TelemetryAsync(system), ActionAsync(system)
        try:
            await _first(telemetry.subscribe_health(), lambda health: health.is_armable, 30)  # MAVSDK's own view
            await action.set_takeoff_altitude(TAKEOFF_ALT_M)
            await action.arm()
            await action.takeoff()
            up = await _first(telemetry.subscribe_position(), lambda p: p.relative_altitude_m > TAKEOFF_ALT_M - 0.3, 60)
            await action.land()
            await _first(telemetry.subscribe_armed(), lambda armed: not armed, 90)
            return up.relative_altitude_m, True
        finally:
            action.destroy()
            telemetry.destroy()
    finally:
        mavsdk.destroy()


def test_mavsdk_takes_off_to_its_altitude_and_lands(request, tmp_path):
    options = VehicleOptions(speedup=request.config.getoption("slidequad_speedup"), state_dir=tmp_path / "vehicle")

    async def main():
        async with Vehicle(options) as vehicle:  # started and ready off the loop; stopped on the way out
            return await asyncio.wait_for(_fly(vehicle.mavsdk_url), 180)

    altitude_m, disarmed = asyncio.run(main())
    assert abs(altitude_m - TAKEOFF_ALT_M) < 0.5 and disarmed
