"""Parameter files: QGC .params and MAVProxy formats, against QGC's layout and pymavlink's mavparm."""

from __future__ import annotations

import struct

import pytest
from pymavlink import mavparm

from gcs_scripts.params_file import ParamsFileError, read_params, write_params

VALUES = {"MPC_XY_P": 2.0, "MPC_XY_VEL_MAX": 0.1, "EKF_GYR_NOISE": 0.015, "CA_KF": 1.1e-05,
          "SIM_BAT_CAP_MAH": 5000.0, "EKF_MAG_DECL": -3.14159265358979, "SQ_CTRL_MODE": 2.0,
          "A_SIXTEEN_CHARS_": 123456.789}


def float32(value: float) -> bytes:
    return struct.pack("<f", value)


def same_float32(read: dict[str, float], written: dict[str, float]) -> bool:
    return read.keys() == written.keys() and all(float32(read[k]) == float32(written[k]) for k in written)


@pytest.mark.parametrize("name, fmt", [("vehicle.params", None), ("vehicle.parm", None), ("vehicle.param", None),
                                       ("qgc.txt", "qgc"), ("mavproxy.txt", "mavproxy")])
def test_round_trip_is_float32_exact_in_both_formats(tmp_path, name, fmt):
    write_params(tmp_path / name, VALUES, fmt=fmt, types={"SQ_CTRL_MODE": 6})
    assert same_float32(read_params(tmp_path / name), VALUES)


def test_qgc_file_has_qgcs_header_and_tab_separated_typed_rows(tmp_path):
    write_params(tmp_path / "v.params", {"MPC_XY_P": 2.0, "SQ_CTRL_MODE": 2, "MPC_XY_VEL_MAX": 0.1}, sysid=3,
                 compid=1, types={"SQ_CTRL_MODE": 6})
    lines = (tmp_path / "v.params").read_text().splitlines()
    assert lines[0] == "# Onboard parameters for Vehicle 3"
    assert lines[2] == "# Vehicle-Id Component-Id Name Value Type"
    assert lines[3:] == ["3\t1\tMPC_XY_P\t2.0\t9", "3\t1\tMPC_XY_VEL_MAX\t0.1\t9", "3\t1\tSQ_CTRL_MODE\t2\t6"]


def test_mavproxy_file_has_padded_name_value_rows(tmp_path):
    write_params(tmp_path / "v.parm", {"MPC_XY_P": 2.0, "EKF_MAG_DECL": -3.14159265358979})
    assert (tmp_path / "v.parm").read_text() == "EKF_MAG_DECL     -3.1415927\nMPC_XY_P         2.0\n"


def test_pymavlink_mavparm_loads_our_mavproxy_file(tmp_path, capsys):
    # GIVEN our MAVProxy-format file WHEN MAVProxy's loader (pymavlink mavparm) reads it
    write_params(tmp_path / "v.parm", VALUES)
    loaded = mavparm.MAVParmDict()
    assert loaded.load(str(tmp_path / "v.parm"))
    # THEN it found every value, float32 for float32, and refused no line
    assert "Invalid line" not in capsys.readouterr().out
    assert same_float32(dict(loaded), VALUES)


def test_reads_a_file_saved_by_pymavlink_mavparm(tmp_path):
    saved = mavparm.MAVParmDict()
    saved.update({"MPC_XY_P": 2.0, "MPC_XY_VEL_MAX": 0.25, "EKF_MAG_DECL": -0.5})
    saved.save(str(tmp_path / "mavproxy.parm"))
    assert read_params(tmp_path / "mavproxy.parm") == {"EKF_MAG_DECL": -0.5, "MPC_XY_P": 2.0, "MPC_XY_VEL_MAX": 0.25}


# As QGroundControl 4.x saves a PX4 vehicle's parameters: full-precision values, integer types as integers.
QGC_SAVED = """# Onboard parameters for Vehicle 1
#
# Stack: PX4 Pro
# Vehicle: Multi-Rotor
# Version: 1.14.0 dev
# Git Revision: 2b8d6ae3b8000000
#
# Vehicle-Id Component-Id Name Value Type
1\t1\tBAT1_N_CELLS\t4\t6
1\t1\tMPC_XY_P\t0.949999988079071045\t9
1\t1\tMPC_XY_VEL_MAX\t12.000000000000000000\t9
"""


def test_reads_a_file_as_qgc_saves_it(tmp_path):
    (tmp_path / "px4.params").write_text(QGC_SAVED)
    assert same_float32(read_params(tmp_path / "px4.params"), {"BAT1_N_CELLS": 4, "MPC_XY_P": 0.95,
                                                               "MPC_XY_VEL_MAX": 12.0})


def test_reads_mission_planner_commas_and_trailing_comments(tmp_path):
    (tmp_path / "mp.param").write_text("#NOTE: saved by Mission Planner\nMPC_XY_P,2.5\nMPC_Z_P,4  # vertical\n"
                                       "SIM_BAT_CELLS 0x04\n")
    assert read_params(tmp_path / "mp.param") == {"MPC_XY_P": 2.5, "MPC_Z_P": 4.0, "SIM_BAT_CELLS": 4.0}


QGC_GOOD = ["# header", "1\t1\tMPC_XY_P\t2.0\t9", "1\t1\tMPC_Z_P\t4.0\t9"]

BAD_LINES = {
    "three fields": ("1\t1\tMPC_Z_P", "line 3: expected 5 fields, as line 2 (qgc format), got 3"),
    "mixed formats": ("MPC_Z_P 4.0", "line 3: expected 5 fields, as line 2 (qgc format), got 2"),
    "value text": ("1\t1\tMPC_Z_P\tfour\t9", "line 3: field 'value': expected a number, got 'four'"),
    "value nan": ("1\t1\tMPC_Z_P\tnan\t9", "line 3: field 'value': 'nan' is not a finite number"),
    "duplicate": ("1\t1\tMPC_XY_P\t3.0\t9", "line 3: MPC_XY_P already set on line 2"),
    "long name": ("1\t1\tMPC_Z_P_IS_TOO_LONG\t4.0\t9", "line 3: field 'name': 'MPC_Z_P_IS_TOO_LONG'"),
    "non-ascii name": ("1\t1\tMPC_Z_\u00dc\t4.0\t9", "line 3: field 'name'"),
    "unknown type": ("1\t1\tMPC_Z_P\t4.0\t99", "line 3: field 'type': 99 is not a MAV_PARAM_TYPE"),
    "type text": ("1\t1\tMPC_Z_P\t4.0\tREAL32", "line 3: field 'type': expected an integer"),
    "int with fraction": ("1\t1\tMPC_Z_P\t4.5\t6", "line 3: value 4.5 is not a MAV_PARAM_TYPE_INT32"),
    "uint8 range": ("1\t1\tMPC_Z_P\t300\t1", "line 3: value 300.0 is not a MAV_PARAM_TYPE_UINT8"),
    "other component": ("1\t154\tMNT_MODE\t1\t9", "line 3: parameters of component 1:154 after 1:1"),
    "sysid text": ("one\t1\tMPC_Z_P\t4.0\t9", "line 3: field 'sysid': expected an integer"),
}


@pytest.mark.parametrize("case", BAD_LINES)
def test_malformed_lines_are_refused_with_their_line_number(tmp_path, case):
    text, expected = BAD_LINES[case]
    path = tmp_path / "bad.params"
    path.write_text("\n".join(QGC_GOOD[:2] + [text]) + "\n")
    with pytest.raises(ParamsFileError) as refused:
        read_params(path)
    assert str(refused.value).startswith(f"{path}: ")
    assert expected in str(refused.value)


@pytest.mark.parametrize("text, expected", [
    ("MPC_XY_P 2.0 9\n", "line 1: expected 5 fields (QGC: sysid compid name value type) or 2"),
    ("MPC_XY_P 2.0\n1\t1\tMPC_Z_P\t4.0\t9\n", "line 2: expected 2 fields, as line 1 (mavproxy format), got 5"),
    ("MPC_XY_P 0xZZ\n", "line 1: field 'value': '0xZZ' is not a hex number"),
])
def test_malformed_mavproxy_files_are_refused(tmp_path, text, expected):
    (tmp_path / "bad.parm").write_text(text)
    with pytest.raises(ParamsFileError, match=expected.replace("(", r"\(").replace(")", r"\)")):
        read_params(tmp_path / "bad.parm")


@pytest.mark.parametrize("kwargs, expected", [
    ({"values": {"MPC_XY_P": float("inf")}}, "'MPC_XY_P': value inf is not a finite number"),
    ({"values": {"MPC_XY_P": 1e39}}, "'MPC_XY_P': value 1e+39 is outside the float32 range"),
    ({"values": {"SQ_CTRL_MODE": 2.5}, "types": {"SQ_CTRL_MODE": 6}}, "value 2.5 is not a MAV_PARAM_TYPE_INT32"),
    ({"values": {"SQ_CTRL_MODE": 2}, "types": {"SQ_CTRL_MODE": 42}}, "type 42 is not a MAV_PARAM_TYPE"),
    ({"values": {"NAME WITH SPACE": 1.0}}, "'NAME WITH SPACE': field 'name'"),
    ({"values": {"MPC_XY_P": 1.0}, "fmt": "json"}, "unknown parameter file format 'json'"),
    ({"values": {"MPC_XY_P": 1.0}, "sysid": 0}, "sysid 0 is not a MAVLink id"),
])
def test_values_a_file_could_not_hold_are_not_written(tmp_path, kwargs, expected):
    with pytest.raises(ParamsFileError, match=expected.replace("(", r"\(").replace("+", r"\+")):
        write_params(tmp_path / "out.params", **kwargs)
    assert not (tmp_path / "out.params").exists()
