"""pymavlink's own MAVLink FTP client (MAVFTP, MAVProxy's ftp module made a library) downloads the
component metadata from `slidequad-sitl` in its own process, as QGC does on connect: the general
file, then the parameter file it names, each matching its CRC; SQ_CTRL_MODE's modes are named, and
it is an Int32 as on the wire; a start-time parameter says rebootRequired."""

from __future__ import annotations

import json
import os
import zlib

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.mavftp import MAVFTP  # noqa: E402

from conftest import E2E_SPEEDUP, free_port  # noqa: E402

WHOLE_FILE = 1 << 20  # MAVFTP.read stops at the end of the file


def test_pymavlinks_ftp_client_downloads_the_metadata_files_the_crcs_name(sitl_process):
    port = free_port()
    sitl = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}"])
    master = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    try:
        master.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert master.wait_heartbeat(timeout=30) is not None
        ftp = MAVFTP(master, 1, 1)
        general_bytes = ftp.read("metadata/general.json", WHOLE_FILE)
        assert general_bytes is not None, sitl.output
        (parameter_type,) = json.loads(general_bytes)["metadataTypes"]
        parameters_bytes = ftp.read(parameter_type["uri"].removeprefix("mftp://"), WHOLE_FILE)
    finally:
        master.close()
    assert parameters_bytes is not None and zlib.crc32(parameters_bytes) == parameter_type["fileCrc"]
    parameters = {p["name"]: p for p in json.loads(parameters_bytes)["parameters"]}
    assert [v["description"] for v in parameters["SQ_CTRL_MODE"]["values"]] == ["Conventional", "Arm only", "Combined"]
    assert (parameters["SQ_CTRL_MODE"]["type"], parameters["SQ_CTRL_MODE"]["default"]) == ("Int32", 2)
    assert parameters["MPC_XY_P"]["type"] == "Float"
    # a parameter read only at start is marked so (QGC then asks for a restart), a live one is not
    assert parameters["SIM_BAT_CAP_MAH"]["rebootRequired"] is True and "rebootRequired" not in parameters["MPC_XY_P"]
    sitl.stop()
