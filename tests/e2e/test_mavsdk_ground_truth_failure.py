"""MAVSDK's ground truth and Failure plugin against `slidequad-sitl` in its own process.

`telemetry.set_rate_ground_truth` (SET_MESSAGE_INTERVAL for HIL_STATE_QUATERNION) then
`telemetry.ground_truth()` (its lat, lon and alt) must give the vehicle's position; `failure.inject`
(MAV_CMD_INJECT_FAILURE) must turn the GPS off and back on as PX4 SITL does, seen through MAVSDK's
own GPS telemetry (SYS_FAILURE_EN defaults to 1, as PX4 SITL), and be refused while it is 0.
"""

from __future__ import annotations

import asyncio
import math
import time

import pytest

pytest.importorskip("mavsdk.asyncio", reason="needs the MAVSDK client library: pip install 'mavsdk>=4'")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.failure import FailureAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.failure import FailureError, FailureResult, FailureType, FailureUnit  # noqa: E402
from mavsdk.plugins.telemetry import FixType  # noqa: E402

from conftest import E2E_SPEEDUP, free_port  # noqa: E402

HOME = (47.397742, 8.545594, 488.0)  # PX4 SITL's default home, where the vehicle boots
WAIT_S = 30.0


async def _until(read, done, what: str, timeout_s: float = WAIT_S):
    deadline = time.monotonic() + timeout_s
    value = None
    while time.monotonic() < deadline:
        value = await read()
        if done(value):
            return value
        await asyncio.sleep(0.2)
    raise AssertionError(f"{what}: not within {timeout_s:g} s; last {value!r}")


async def _session(url: str, body):
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    plugins = []
    try:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(timeout_s=WAIT_S)
        assert system is not None, f"no autopilot on {url}"
        telemetry, failure = TelemetryAsync(system), FailureAsync(system)
        plugins.extend([telemetry, failure])
        return await asyncio.wait_for(body(telemetry, failure), 120.0)
    finally:
        for plugin in plugins:
            plugin.destroy()
        mavsdk.destroy()


async def _ground_truth_and_gps_off_on(telemetry, failure):
    # ground truth at 10 Hz: the vehicle resting at home
    await telemetry.set_rate_ground_truth(10.0)
    # (MAVSDK's ground truth is NaN until the first HIL_STATE_QUATERNION)
    truth = await _until(telemetry.ground_truth, lambda t: math.isfinite(t.latitude_deg), "a ground truth")
    # the GPS has a fix; off: after a second MAVSDK sees no GPS; OK: the fix is back
    await _until(telemetry.gps_info, lambda g: g.fix_type == FixType.FIX_3D, "a 3-D fix")
    await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
    off = await _until(telemetry.gps_info, lambda g: g.fix_type == FixType.NO_GPS, "no GPS after OFF")
    await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OK, 0)
    back = await _until(telemetry.gps_info, lambda g: g.fix_type == FixType.FIX_3D, "the fix after OK")
    # what the board cannot do
    try:
        await failure.inject(FailureUnit.SENSOR_GPS, FailureType.GARBAGE, 0)
        unsupported = None
    except FailureError as error:
        unsupported = error.result
    return truth, off, back, unsupported


@pytest.mark.timeout(180)
def test_mavsdk_ground_truth_is_the_vehicles_position_and_failure_inject_turns_the_gps_off_and_on(sitl_process):
    port = free_port()
    sitl = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}"])
    try:
        truth, off, back, unsupported = asyncio.run(_session(f"udpout://127.0.0.1:{port}",
                                                             _ground_truth_and_gps_off_on))
    except AssertionError as error:
        raise AssertionError(f"{error}\n--- slidequad-sitl output:\n{sitl.stop()}") from None
    sitl.stop()
    print(f"\nground truth {truth}; GPS off {off}; back {back}")
    # THEN MAVSDK's ground truth is where the vehicle rests: home, to the centimetre
    assert truth.latitude_deg == pytest.approx(HOME[0], abs=1e-7)
    assert truth.longitude_deg == pytest.approx(HOME[1], abs=1e-7)
    assert truth.absolute_altitude_m == pytest.approx(HOME[2], abs=0.05)
    # AND the GPS went silent (PX4's NO_GPS report) and came back with its 12 satellites
    assert off.num_satellites == 255 and back.num_satellites == 12
    assert unsupported == FailureResult.UNSUPPORTED


async def _inject_refused(telemetry, failure):
    await _until(telemetry.gps_info, lambda g: g.fix_type == FixType.FIX_3D, "a 3-D fix")
    try:
        await failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 1)
    except FailureError as error:
        return error.result
    return FailureResult.SUCCESS


@pytest.mark.timeout(120)
def test_mavsdk_failure_inject_is_refused_while_sys_failure_en_is_0(sitl_process):
    port = free_port()
    sitl = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}",
                         "--param", "SYS_FAILURE_EN=0"])
    try:
        result = asyncio.run(_session(f"udpout://127.0.0.1:{port}", _inject_refused))
    finally:
        sitl.stop()
    # MAVSDK reads SYS_FAILURE_EN (an INT32) when its Failure plugin starts, and answers DISABLED
    # without sending
    assert result is FailureResult.DISABLED
