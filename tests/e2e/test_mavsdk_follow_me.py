"""MAVSDK's FollowMe plugin (the real C++ client) against `slidequad-sitl` in its own process.

What PX4's test_multicopter_follow_me.py does with it: set_config (the FLW_TGT_* parameters,
FLW_TGT_ALT_M an INT32), start() (DO_SET_MODE to AUTO.FOLLOW_TARGET, then is_active() once the
heartbeat shows it), set_target_location() (FOLLOW_TARGET), stop() (back to Hold). The target
stands 20 m north of home: the vehicle, taken off with action.takeoff(), ends FLW_TGT_DST south of
it (FLW_TGT_FA 180 from a still target's course, north) at FLW_TGT_HT above home, facing it.
The vehicle runs 4x real time, so the target is reported at 4 Hz of wall time (1 Hz simulated),
not at MAVSDK's own 1 Hz wall-clock resend, which the vehicle would see as a target gone stale.
"""

from __future__ import annotations

import asyncio
import math
import time

import pytest

pytest.importorskip("mavsdk.asyncio", reason="needs the MAVSDK client library: pip install 'mavsdk>=4'")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.follow_me import FollowMeAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.follow_me import Config, TargetLocation  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode  # noqa: E402
from pymavlink import mavextra  # noqa: E402

from conftest import E2E_SPEEDUP, free_port  # noqa: E402

SPEEDUP = float(E2E_SPEEDUP)
HEIGHT_M, DISTANCE_M, TARGET_NORTH_M = 8.0, 8.0, 20.0


async def poll(read, done, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while True:
        value = await read()
        if done(value):
            return value
        assert time.monotonic() < deadline, f"{what}: not within {timeout_s:g} s; last {value!r}"
        await asyncio.sleep(0.2)


async def follow_me(url: str) -> dict:
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(url)
    system = await mavsdk.first_autopilot(timeout_s=30.0)
    assert system is not None, f"no autopilot on {url}"
    telemetry, action, follow = TelemetryAsync(system), ActionAsync(system), FollowMeAsync(system)
    try:
        await poll(telemetry.health, lambda h: h.is_global_position_ok and h.is_home_position_ok and h.is_armable,
                   60.0, "health")
        home = await telemetry.home()
        await action.arm()
        await action.takeoff()
        await poll(telemetry.flight_mode, lambda m: m == FlightMode.HOLD, 30.0, "holding after the takeoff")
        await poll(telemetry.position, lambda p: p.relative_altitude_m > 2.0, 30.0, "climbed")
        await follow.set_config(Config(follow_height_m=HEIGHT_M, follow_distance_m=DISTANCE_M, responsiveness=0.1,
                                       altitude_mode=Config.FollowAltitudeMode.CONSTANT, max_tangential_vel_m_s=8.0,
                                       follow_angle_deg=180.0))
        await follow.start()
        await poll(follow.is_active, bool, 5.0, "follow-me active")
        lat, lon = mavextra.gps_offset(home.latitude_deg, home.longitude_deg, 0.0, TARGET_NORTH_M)
        target = TargetLocation(latitude_deg=lat, longitude_deg=lon, absolute_altitude_m=home.absolute_altitude_m,
                                velocity_x_m_s=0.0, velocity_y_m_s=0.0, velocity_z_m_s=0.0)
        for _ in range(40):  # 40 s simulated, reported at 1 Hz simulated
            await follow.set_target_location(target)
            await asyncio.sleep(1.0 / SPEEDUP)
        followed = {"mode": await telemetry.flight_mode(), "ned": (await telemetry.position_velocity_ned()).position,
                    "relative_alt_m": (await telemetry.position()).relative_altitude_m,
                    "heading_deg": (await telemetry.heading()).heading_deg}
        await follow.stop()
        followed["after_stop"] = await poll(telemetry.flight_mode, lambda m: m == FlightMode.HOLD, 10.0, "hold")
        return followed
    finally:
        for plugin in (follow, action, telemetry):
            if hasattr(plugin, "destroy"):
                plugin.destroy()


@pytest.mark.timeout(180)
def test_mavsdk_follow_me_follows_a_target_from_behind_at_the_configured_height(sitl_process):
    port = free_port()
    sitl = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}"])
    try:
        followed = asyncio.run(asyncio.wait_for(follow_me(f"udpout://127.0.0.1:{port}"), 150.0))
    except AssertionError as error:
        raise AssertionError(f"{error}\n--- slidequad-sitl output:\n{sitl.stop()}") from None
    sitl.stop()
    print(f"\nMAVSDK follow me: {followed}")
    assert followed["mode"] == FlightMode.FOLLOW_ME
    ned = followed["ned"]
    assert math.hypot(ned.north_m - (TARGET_NORTH_M - DISTANCE_M), ned.east_m) < 1.0
    assert abs(followed["relative_alt_m"] - HEIGHT_M) < 0.5
    assert min(followed["heading_deg"], 360.0 - followed["heading_deg"]) < 5.0  # facing north, the target
    assert followed["after_stop"] == FlightMode.HOLD
