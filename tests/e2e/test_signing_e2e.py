"""MAVLink 2 signing against `slidequad-sitl` as a process: our own GCS (pymavlink, `slidequad-gcs`'s
client) with and without the key, MAVProxy's `signing setup`, and the key kept across a restart."""

from __future__ import annotations

import importlib.util
import json

import pytest
from conftest import E2E_SPEEDUP, free_port

from gcs_scripts import mission_client as mc
from gcs_scripts import param_client

mavlink = mc.mavlink
PASSPHRASE = "sliding-arms"  # MAVProxy's `signing setup` takes one word
PARAM = "MPC_XY_VEL_MAX"
HOME = (47.397742, 8.545594)


def summary_of(output: str) -> dict:
    """The --json-summary line of a stopped vehicle's output."""
    return json.loads([line for line in output.splitlines() if line.startswith("{")][-1])


def test_a_signed_gcs_commands_the_vehicle_unsigned_and_wrong_key_ones_get_nothing_and_the_key_persists(
        sitl_process, tmp_path):
    port, state_dir = free_port(), tmp_path / "state"
    args = ["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}", "--json-summary"]
    vehicle = sitl_process([*args, "--signing-passphrase", PASSPHRASE], state_dir=state_dir)
    url = f"udpout:127.0.0.1:{port}"
    signed = mc.connect(url, key=mc.signing_key(PASSPHRASE))
    try:
        # the signed GCS uploads a mission and sets a parameter
        mc.upload_mission(signed, mc.relative_waypoints(*HOME, [(1.0, 1.0, 2.0), (2.0, 1.0, 2.0)]))
        assert param_client.set(signed, PARAM, 3.0) == pytest.approx(3.0)
        # an unsigned GCS and one with another key hear nothing they could act on (no heartbeat
        # they accept), and what they send changes nothing
        for key in (None, mc.signing_key("not the key")):
            with pytest.raises(mc.GcsError):
                mc.connect(url, timeout_s=3.0, source_system=254, key=key)
        intruder = mc.mavutil.mavlink_connection(url, source_system=253, source_component=190)
        try:
            intruder.mav.param_set_send(1, 1, PARAM.encode(), 9.0, mavlink.MAV_PARAM_TYPE_REAL32)
            intruder.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0)
            intruder.mav.mission_clear_all_send(1, 1, mavlink.MAV_MISSION_TYPE_MISSION)
        finally:
            intruder.close()
        assert param_client.get(signed, PARAM).value == pytest.approx(3.0)
        assert len(mc.download_mission(signed)) == 2
        assert not mc.recv(signed, "HEARTBEAT", 5.0).base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        # the signed GCS arms it (and disarms it before it disarms itself, not having taken off)
        mc.wait_armable(signed)
        mc.arm(signed)
        assert mc.command(signed, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavlink.MAV_RESULT_ACCEPTED
    finally:
        signed.close()
    counts = summary_of(vehicle.stop())["signing"]
    assert counts["enabled"] and counts["signed"] > 0 and counts["refused_replay"] == 0
    assert counts["refused_unsigned"] >= 4 and counts["refused_bad_signature"] >= 1
    assert "refused unsigned" in vehicle.output and "refused wrongly signed" in vehicle.output

    # WHEN the vehicle restarts without the flag, the stored key still rules
    vehicle = sitl_process(args, state_dir=state_dir)
    assert "MAVLink 2 signing on" in vehicle.output
    signed = mc.connect(url, key=mc.signing_key(PASSPHRASE))
    try:
        assert param_client.get(signed, PARAM).value == pytest.approx(3.0)
    finally:
        signed.close()
    with pytest.raises(mc.GcsError):
        mc.connect(url, timeout_s=3.0, source_system=254)


@pytest.mark.skipif(importlib.util.find_spec("MAVProxy") is None, reason="MAVProxy is not installed")
def test_mavproxy_signing_setup_turns_signing_on_and_then_signs_its_commands(sitl_process, tmp_path):
    from mavproxy_driver import MavproxyDriver, MavproxyError
    port = free_port()
    vehicle = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}",
                            "--json-summary", "--wipe"])
    mp = MavproxyDriver(f"udpout:127.0.0.1:{port}", tmp_path, ["--streamrate=1"])
    try:
        mp.expect(r"online system 1", 30.0, since=0)
        # MAVProxy sends SETUP_SIGNING (unsigned: the vehicle is not signing yet), then signs itself
        mp.command(f"signing setup {PASSPHRASE}", r"Setup signing key", 10.0)
        mp.expect(r"Received \d+ parameters", 60.0, since=0)  # its parameter download, signed once it has the key
        mp.send(f"param set {PARAM} 2.5")
        for attempt in range(5):  # MAVProxy retries the set itself; each fetch prints the value held
            try:
                mp.command(f"param fetch {PARAM}", rf"{PARAM} = 2\.5", 3.0)
                break
            except MavproxyError:
                if attempt == 4:
                    raise
    finally:
        mp.close()
    # a GCS with the same passphrase is accepted, and the value is the one MAVProxy set signed
    signed = mc.connect(f"udpout:127.0.0.1:{port}", key=mc.signing_key(PASSPHRASE))
    try:
        assert param_client.get(signed, PARAM).value == pytest.approx(2.5)
    finally:
        signed.close()
    counts = summary_of(vehicle.stop())["signing"]
    assert counts["enabled"] and counts["key_changes"] == 1 and counts["signed"] > 0
