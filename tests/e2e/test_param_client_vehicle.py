"""gcs_scripts.param_client against `slidequad-sitl` in its own process, over UDP: floats, and
integers in each profile's encoding (px4 bytewise, ardupilot C-cast)."""

from __future__ import annotations

import struct

import pytest
from conftest import E2E_SPEEDUP, free_port

from firmware_sim.emulator_params import default_store
from gcs_scripts import mission_client as mc
from gcs_scripts import param_client
from gcs_scripts.param_client import ParamRefused
from gcs_scripts.params_file import read_params, write_params


def float32(value: float) -> bytes:
    return struct.pack("<f", value)


@pytest.fixture
def start_vehicle(sitl_process):
    """Start a vehicle of a profile with its default parameters; a pymavlink connection to it."""
    masters = []

    def start(profile: str = "px4"):
        port = free_port()
        sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}",
                      "--profile", profile])
        masters.append(mc.connect(f"udpout:127.0.0.1:{port}"))
        return masters[-1]

    yield start
    for master in masters:
        master.close()


@pytest.fixture
def vehicle(start_vehicle):
    return start_vehicle("px4")


def test_fetch_all_gets_the_whole_table_which_a_params_file_keeps_exactly(vehicle, tmp_path):
    # WHEN the GCS fetches every parameter
    fetched = param_client.fetch_all(vehicle, timeout_s=15)
    # THEN it has the vehicle's whole table, in index order 0..count-1, with the default values
    store = default_store()
    assert len(fetched) == len(store) > 100
    assert [p.index for p in fetched.values()] == list(range(len(store)))
    assert list(fetched) == [definition.name for definition in store]
    assert all(float32(p.value) == float32(store.get(name)) for name, p in fetched.items())
    # AND a parameter file of them (both formats) reads back float32 for float32
    values = {name: p.value for name, p in fetched.items()}
    types = {name: p.type for name, p in fetched.items()}
    for path in (tmp_path / "vehicle.params", tmp_path / "vehicle.parm"):
        write_params(path, values, types=types)
        read_back = read_params(path)
        assert list(read_back) == sorted(values)
        assert all(float32(read_back[name]) == float32(value) for name, value in values.items())
    # AND the integers are INT32, decoded from their bytes: the QGC file says type 6 and a whole number
    assert (fetched["SQ_CTRL_MODE"].type, fetched["SQ_CTRL_MODE"].value) == (mc.mavlink.MAV_PARAM_TYPE_INT32, 2)
    rows = {line.split("\t")[2]: line.split("\t")[3:] for line in (tmp_path / "vehicle.params").read_text().splitlines()
            if not line.startswith("#")}
    assert rows["SQ_CTRL_MODE"] == ["2", "6"] and rows["MPC_XY_P"] == ["2.0", "9"]


def test_get_set_and_refusal_of_an_out_of_range_value(vehicle):
    # GIVEN the horizontal position gain at its default (2.0, range 0-20)
    before = param_client.get(vehicle, "MPC_XY_P")
    assert (before.name, before.value, before.type) == ("MPC_XY_P", 2.0, 9)
    # WHEN it is set to a valid value THEN the vehicle holds it, and a read says so
    assert param_client.set(vehicle, "MPC_XY_P", 2.5) == 2.5
    assert param_client.get(vehicle, "MPC_XY_P").value == 2.5
    # WHEN it is set out of range THEN the set is refused and the value is unchanged
    with pytest.raises(ParamRefused) as refused:
        param_client.set(vehicle, "MPC_XY_P", 25.0)
    assert refused.value.held == 2.5
    assert param_client.get(vehicle, "MPC_XY_P").value == 2.5
    # AND a name the vehicle does not have is answered (PARAM_ERROR DOES_NOT_EXIST) for reads and
    # writes: the errors are the vehicle's answers, not the client's time-outs, and not refusals
    with pytest.raises(mc.GcsError, match="cannot read NO_SUCH_PARAM: .*DOES_NOT_EXIST") as unknown_read:
        param_client.get(vehicle, "NO_SUCH_PARAM", timeout_s=3)
    with pytest.raises(mc.GcsError, match="has no parameter NO_SUCH_PARAM") as unknown_write:
        param_client.set(vehicle, "NO_SUCH_PARAM", 1.0, timeout_s=3, param_type=mc.mavlink.MAV_PARAM_TYPE_REAL32)
    assert not isinstance(unknown_read.value, ParamRefused) and not isinstance(unknown_write.value, ParamRefused)


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_an_integer_parameter_is_read_and_written_in_the_profiles_encoding(start_vehicle, profile):
    # GIVEN a vehicle of each profile: PX4 puts an INT32's bytes in param_value, ArduPilot the number
    master = start_vehicle(profile)
    before = param_client.get(master, "NAV_DLL_ACT")
    assert (before.type, before.value) == (mc.mavlink.MAV_PARAM_TYPE_INT32, 0)
    # WHEN the GCS sets it (reading the type first) THEN the vehicle holds the integer
    assert param_client.set(master, "NAV_DLL_ACT", 2) == 2
    assert param_client.get(master, "NAV_DLL_ACT").value == 2
    # AND out of range is refused with the old value echoed, a fraction refused before sending
    with pytest.raises(ParamRefused) as refused:
        param_client.set(master, "NAV_DLL_ACT", 7)
    assert refused.value.held == 2
    with pytest.raises(ValueError, match="not a whole number"):
        param_client.set(master, "NAV_DLL_ACT", 2.5)
    # AND the floats are as they were
    assert param_client.set(master, "COM_DISARM_LAND", 3.5) == 3.5
