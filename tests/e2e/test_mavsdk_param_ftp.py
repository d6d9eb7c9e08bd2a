"""MAVSDK's FTP client (the real C++ one) against `slidequad-sitl`, in the flow of PX4's own MAVSDK
test of the parameter file: every parameter listed by the parameter protocol (`get_all_params`;
MAVSDK 4 lists by PARAM_VALUE whatever FTP the vehicle offers) equals, bit for bit, what the
downloaded `@PARAM/param.pck?withdefaults=1` says; a one-entry param.pck uploaded sets its
parameter, which MAVSDK reads back; an upload the vehicle refuses fails the transfer."""

from __future__ import annotations

import asyncio
import struct

import pytest

pytest.importorskip("mavsdk.asyncio", reason="needs the MAVSDK client library: pip install 'mavsdk>=4'")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.ftp import FtpAsync, FtpError  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from pymavlink.mavftp import MAVFTP  # noqa: E402

from conftest import E2E_SPEEDUP, free_port  # noqa: E402

CALL_BOUND_S = 30.0  # outer bound on one MAVSDK call (its own retries decide success)


def one_float_file(name: str, value: float, magic: int = 0x671B) -> bytes:
    body = bytes([4, (len(name) - 1) << 4]) + name.encode() + struct.pack("<f", value)
    return struct.pack("<HHH", magic, 1, 6 + len(body)) + body


async def _session(url: str, tmp_path) -> dict:
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    plugins = []
    try:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(timeout_s=30.0)
        assert system is not None, f"MAVSDK discovered no autopilot on {url}"
        param, ftp = ParamAsync(system), FtpAsync(system)
        plugins += [param, ftp]

        async def call(coroutine):
            return await asyncio.wait_for(coroutine, CALL_BOUND_S)

        async def transfer(generator):
            async def drain():
                return [result async for result, _ in generator][-1]
            return await call(drain())

        everything = await call(param.get_all_params())
        seen = {"ints": {p.name: p.value for p in everything.int_params},
                "floats": {p.name: p.value for p in everything.float_params}}
        await transfer(ftp.download("@PARAM/param.pck?withdefaults=1", str(tmp_path), True))
        seen["packed"] = (tmp_path / "param.pck?withdefaults=1").read_bytes()
        seen["original"] = await call(param.get_param_float("MPC_XY_P"))
        upload = tmp_path / "up" / "param.pck"
        upload.parent.mkdir()
        upload.write_bytes(one_float_file("MPC_XY_P", seen["original"] + 1.0))
        await transfer(ftp.upload(str(upload), "@PARAM"))
        seen["updated"] = await call(param.get_param_float("MPC_XY_P"))
        upload.write_bytes(one_float_file("MPC_XY_P", 7.0, magic=0x671C))  # defaults do not go up
        with pytest.raises(FtpError):
            await transfer(ftp.upload(str(upload), "@PARAM"))
        seen["after_refusal"] = await call(param.get_param_float("MPC_XY_P"))
        return seen
    finally:
        for plugin in plugins:
            plugin.destroy()
        mavsdk.destroy()


@pytest.mark.timeout(180)
def test_mavsdk_downloads_the_parameter_file_equal_to_the_list_and_uploads_one_entry(sitl_process, tmp_path):
    # GIVEN a px4-profile vehicle and MAVSDK connected to it
    port = free_port()
    sitl = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}"])
    # WHEN MAVSDK lists the parameters, downloads param.pck and uploads a one-entry file (PX4's test)
    try:
        seen = asyncio.run(_session(f"udpout://127.0.0.1:{port}", tmp_path))
    except (AssertionError, FtpError, asyncio.TimeoutError) as error:
        raise AssertionError(f"{error!r}\n--- slidequad-sitl output:\n{sitl.stop()}") from None
    # THEN the file decodes (pymavlink's reader) to the listed parameters, types and float32 bits
    decoded = MAVFTP.ftp_param_decode(seen["packed"])
    packed = {name.decode(): (kind, value) for name, value, kind in decoded.params}
    listed = {name: (3, value) for name, value in seen["ints"].items()}
    listed.update({name: (4, value) for name, value in seen["floats"].items()})
    assert len(listed) > 100 and packed.keys() == listed.keys()
    for name, (kind, value) in listed.items():
        layout = "<i" if kind == 3 else "<f"
        assert (packed[name][0], struct.pack(layout, packed[name][1])) == (kind, struct.pack(layout, value)), name
    # AND the upload set MPC_XY_P, and the refused one left it
    assert seen["updated"] == pytest.approx(seen["original"] + 1.0) == seen["after_refusal"]
    sitl.stop()
