"""MAVProxy's `param set` on an integer parameter of `slidequad-sitl`, with each profile.

MAVProxy decodes an integer PARAM_VALUE from a PX4 autopilot bytewise and remembers its type, so
its PARAM_SET carries the integer's bytes typed INT32, which our px4 profile requires; from
ArduPilot it takes the float as the number and sends it back so (C-cast). Either way the set is
checked by reading the parameter back (`param fetch`), and a float parameter is set alongside.

The list: MAVProxy fetches `@PARAM/param.pck` by FTP first, which both profiles serve (as PX4 and
ArduPilot do). From that file it marks every parameter REAL32 (it assumes ArduPilot's C-cast), so
its PARAM_SET of an integer to a px4 vehicle is typed REAL32, which PX4 ignores (type mismatch):
the same with a real PX4 serving param.pck. Against px4 it is therefore run with `param_ftp` off,
listing by PARAM_VALUE (which carries the types); against ardupilot the list comes by FTP.
"""

from __future__ import annotations

import pytest
from conftest import E2E_SPEEDUP, free_port
from mavproxy_driver import MavproxyDriver, MavproxyError

# How MAVProxy prints a fetched value: an integer decoded from PX4's bytes as an int, a C-cast
# value as the float it received
PRINTED = {"px4": ("2", "3.5000000"), "ardupilot": ("2.0000000", "3.5000000")}
LIST = {"px4": (["--cmd=set param_ftp 0"], r"Received \d+ parameters$"),
        "ardupilot": ([], r"Received \d+ parameters \(ftp\)")}


@pytest.mark.timeout(120)
@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_mavproxy_sets_an_integer_and_a_float_parameter(profile, sitl_process, tmp_path):
    port = free_port()
    sitl = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}",
                         "--profile", profile, "--wipe"])
    options, listed = LIST[profile]
    mp = MavproxyDriver(f"udpout:127.0.0.1:{port}", tmp_path, ["--streamrate=1", *options])
    integer, real = PRINTED[profile]
    try:
        # GIVEN MAVProxy with the vehicle's whole parameter list (px4: it learns each type from it)
        mp.expect(listed, 60.0, since=0)
        # WHEN it sets NAV_DLL_ACT (INT32) and COM_DISARM_LAND (REAL32)
        mp.send("param set NAV_DLL_ACT 2")
        mp.send("param set COM_DISARM_LAND 3.5")
        # THEN reading them back gives the new values, and no set failed
        for name, printed in (("NAV_DLL_ACT", integer), ("COM_DISARM_LAND", real)):
            for attempt in range(10):
                try:
                    mp.command(f"param fetch {name}", rf"\b{name} = {printed}\b", 2.0)
                    break
                except MavproxyError:
                    if attempt == 9:
                        raise
        assert "Failed to set" not in mp.output()
    except AssertionError as exc:
        mp.close()
        raise AssertionError(f"{exc}\n--- slidequad-sitl ---\n{sitl.stop()}") from None
    finally:
        mp.close()
    sitl.stop()
