"""MAVSDK's param plugin (the real C++ client) against `slidequad-sitl`: integer parameters are INT32
in the profile's encoding, so `set_param_int` / `get_param_int` work on them and the float calls
on floats, and each call on the other type is refused as MAVSDK refuses it (WRONG_TYPE)."""

from __future__ import annotations

import asyncio

import pytest

pytest.importorskip("mavsdk.asyncio", reason="needs the MAVSDK client library: pip install 'mavsdk>=4'")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync, ParamError, ParamResult  # noqa: E402

from conftest import E2E_SPEEDUP, free_port  # noqa: E402

CALL_BOUND_S = 20.0  # outer bound on one MAVSDK call (its own retries decide success)


async def _param_session(url: str) -> dict:
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    param = None
    try:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(timeout_s=30.0)
        assert system is not None, f"MAVSDK discovered no autopilot on {url}"
        param = ParamAsync(system)

        async def call(coroutine):
            return await asyncio.wait_for(coroutine, CALL_BOUND_S)

        async def refusal(coroutine) -> ParamResult:
            with pytest.raises(ParamError) as refused:
                await call(coroutine)
            return refused.value.result

        seen = {"int_before": await call(param.get_param_int("NAV_DLL_ACT"))}
        await call(param.set_param_int("NAV_DLL_ACT", 2))
        seen["int_after"] = await call(param.get_param_int("NAV_DLL_ACT"))
        await call(param.set_param_float("COM_DISARM_LAND", 3.5))
        seen["float_after"] = await call(param.get_param_float("COM_DISARM_LAND"))
        seen["float_read_of_int"] = await refusal(param.get_param_float("NAV_DLL_ACT"))
        seen["int_read_of_float"] = await refusal(param.get_param_int("COM_DISARM_LAND"))
        everything = await call(param.get_all_params())
        seen["ints"] = {p.name: p.value for p in everything.int_params}
        seen["floats"] = {p.name: p.value for p in everything.float_params}
        return seen
    finally:
        if param is not None:
            param.destroy()
        mavsdk.destroy()


@pytest.mark.timeout(180)
@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_mavsdk_sets_and_gets_integer_and_float_parameters_by_their_type(sitl_process, profile):
    # GIVEN a vehicle of the profile and MAVSDK connected to it
    port = free_port()
    sitl = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}",
                         "--profile", profile])
    # WHEN MAVSDK reads and writes NAV_DLL_ACT (INT32) and COM_DISARM_LAND (REAL32)
    try:
        seen = asyncio.run(_param_session(f"udpout://127.0.0.1:{port}"))
    except (AssertionError, ParamError, asyncio.TimeoutError) as error:
        raise AssertionError(f"{error!r}\n--- slidequad-sitl output:\n{sitl.stop()}") from None
    # THEN the integer calls work on the integer and the float calls on the float
    assert (seen["int_before"], seen["int_after"], seen["float_after"]) == (0, 2, 3.5)
    # AND the other type's call is refused by MAVSDK itself, from the type the vehicle reported
    assert seen["float_read_of_int"] == seen["int_read_of_float"] == ParamResult.WRONG_TYPE
    # AND the whole list sorts every parameter by its type, with the values the vehicle holds
    assert seen["ints"]["NAV_DLL_ACT"] == 2 and seen["ints"]["SQ_CTRL_MODE"] == 2
    assert seen["floats"]["COM_DISARM_LAND"] == 3.5 and "MPC_XY_P" in seen["floats"]
    assert "SQ_CTRL_MODE" not in seen["floats"] and "MPC_XY_P" not in seen["ints"]
    sitl.stop()
