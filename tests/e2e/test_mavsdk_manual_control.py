"""MAVSDK's ManualControl plugin flying `slidequad-sitl` (PX4 profile) in its own process, as
MAVSDK's manual_control example does: sticks streamed with `set_manual_control_input` (MANUAL_CONTROL:
x pitch, y roll, z throttle 0..1, r yaw), `start_position_control()` (DO_SET_MODE Position), arm,
throttle up to climb, centre to hold, pitch forward to fly north."""

from __future__ import annotations

import asyncio
import time

import pytest

pytest.importorskip("mavsdk.asyncio", reason="needs the MAVSDK client library: pip install 'mavsdk>=4'")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.manual_control import ManualControlAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode  # noqa: E402

from conftest import E2E_SPEEDUP, free_port  # noqa: E402

WAIT_S = 60.0
STICK_PERIOD_S = 0.05  # the example streams at 10-20 Hz; PX4 counts the input lost after COM_RC_LOSS_T 0.5 s


class Sticks:
    """A MANUAL_CONTROL stream of the current stick positions while the test runs."""

    def __init__(self, manual: ManualControlAsync):
        self.manual, self.x, self.y, self.z, self.r = manual, 0.0, 0.0, 0.5, 0.0
        self._task = asyncio.ensure_future(self._stream())

    async def _stream(self):
        while True:
            await self.manual.set_manual_control_input(self.x, self.y, self.z, self.r)
            await asyncio.sleep(STICK_PERIOD_S)

    def stop(self):
        self._task.cancel()


async def _until(read, done, what: str):
    deadline = time.monotonic() + WAIT_S
    while True:
        value = await read()
        if done(value):
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {WAIT_S:g} s; last {value}")
        await asyncio.sleep(0.05)


async def _fly(url: str) -> dict:
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    plugins = []
    try:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(timeout_s=WAIT_S)
        telemetry, action, manual = TelemetryAsync(system), ActionAsync(system), ManualControlAsync(system)
        plugins += [telemetry, action, manual]
        await _until(telemetry.health, lambda h: h.is_global_position_ok and h.is_home_position_ok, "healthy")
        sticks = Sticks(manual)
        try:
            await asyncio.sleep(0.5)
            await manual.start_position_control()
            await _until(telemetry.flight_mode, lambda m: m == FlightMode.POSCTL, "Position mode")
            await action.arm()
            sticks.z = 1.0  # full throttle: climb
            await _until(telemetry.position_velocity_ned, lambda pv: pv.position.down_m < -4.0, "climbed 4 m")
            sticks.z = 0.5
            await asyncio.sleep(3.0)
            held = (await telemetry.position_velocity_ned()).position
            await asyncio.sleep(2.0)
            still = (await telemetry.position_velocity_ned()).position
            sticks.x = 0.5  # pitch forward: north at yaw 0
            await asyncio.sleep(3.0)
            moved = (await telemetry.position_velocity_ned()).position
            sticks.x = 0.0
            return {"held_m": held.down_m, "still_m": still.down_m, "north_m": moved.north_m - still.north_m,
                    "mode": await telemetry.flight_mode()}
        finally:
            sticks.stop()
    finally:
        for plugin in plugins:
            plugin.destroy()
        mavsdk.destroy()


@pytest.mark.timeout(240)
def test_mavsdk_manual_control_climbs_holds_and_flies_forward_in_position_mode(sitl_process):
    port = free_port()
    sitl = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}"])
    try:
        flown = asyncio.run(asyncio.wait_for(_fly(f"udpout://127.0.0.1:{port}"), 200.0))
    except AssertionError as error:
        raise AssertionError(f"{error}\n--- slidequad-sitl output:\n{sitl.stop()}") from None
    sitl.stop()
    print(f"\nmanual control: {flown}")
    assert flown["mode"] == FlightMode.POSCTL
    assert abs(flown["still_m"] - flown["held_m"]) < 0.2  # mid stick holds the altitude
    assert flown["north_m"] > 1.0                            # forward stick flies north
