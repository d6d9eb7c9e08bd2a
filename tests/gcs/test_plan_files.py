"""Mission files both ways: QGC .plan and QGC WPL 110, against QGC's layout and pymavlink's mavwp."""

from __future__ import annotations

import copy
import importlib.util
import json
import math
import os
import warnings
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import pymap3d  # noqa: E402
import pytest  # noqa: E402
from pymavlink import mavutil, mavwp  # noqa: E402

from gcs_scripts.plan_files import (Plan, PlanFileError, PlanItem, read_plan, read_qgc_plan, read_wpl,  # noqa: E402
                                    write_plan, write_qgc_plan, write_wpl)

mavlink = mavutil.mavlink
NAN = math.nan
HOME = (47.397742, 8.545594, 488.0)

PLAN = Plan(items=(
    PlanItem(mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_FRAME_MISSION, (1.0, 0.5, -1.0, 0.0), 0.0, 0.0, 0.0),
    PlanItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.3, 0.0, NAN),
             47.3977510, 8.5456073, 1.0),
    PlanItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, (2.5, 0.3, 0.0, float("nan")),
             47.397760982843251, 8.545620147716232, 2.0),
    PlanItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_LOCAL_NED, (0.0, 0.15, 0.0, 90.0), 1.25, -2.5, -1.5,
             autocontinue=False),
    PlanItem(mavlink.MAV_CMD_DO_JUMP, mavlink.MAV_FRAME_MISSION, (2.0, 3.0, 0.0, 0.0), 0.0, 0.0, 0.0),
    PlanItem(mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_FRAME_GLOBAL, (0.0, 0.0, 0.0, NAN), NAN, NAN, 488.0),
), home=HOME)


def test_plan_to_waypoints_to_plan_is_exact(tmp_path):
    # GIVEN a plan with NaN params, DO_ items, local and global frames, a DO_JUMP and 1e-7 deg digits
    write_plan(tmp_path / "a.plan", PLAN)
    # WHEN it goes .plan -> Plan -> .waypoints -> Plan -> .plan
    from_plan = read_plan(tmp_path / "a.plan")
    write_plan(tmp_path / "b.waypoints", from_plan)
    from_wpl = read_plan(tmp_path / "b.waypoints")
    write_plan(tmp_path / "c.plan", from_wpl)
    # THEN every Plan equals the original and the two .plan files are identical
    assert from_plan == PLAN
    assert from_wpl == PLAN
    assert read_plan(tmp_path / "c.plan") == PLAN
    assert (tmp_path / "a.plan").read_text() == (tmp_path / "c.plan").read_text()


def test_waypoints_to_plan_to_waypoints_is_exact(tmp_path):
    write_wpl(tmp_path / "a.waypoints", PLAN)
    write_qgc_plan(tmp_path / "b.plan", read_wpl(tmp_path / "a.waypoints"))
    write_wpl(tmp_path / "c.txt", read_qgc_plan(tmp_path / "b.plan"))
    assert read_plan(tmp_path / "c.txt") == PLAN
    assert (tmp_path / "a.waypoints").read_text() == (tmp_path / "c.txt").read_text()


def test_plan_without_home_round_trips_as_nulls_and_zero_home_line(tmp_path):
    plan = Plan(PLAN.items[:2])
    write_plan(tmp_path / "a.plan", plan)
    write_plan(tmp_path / "a.waypoints", plan)
    assert json.loads((tmp_path / "a.plan").read_text())["mission"]["plannedHomePosition"] == [None, None, None]
    assert (tmp_path / "a.waypoints").read_text().splitlines()[1].split("\t")[8:11] == ["0.0", "0.0", "0.0"]
    assert read_plan(tmp_path / "a.plan") == plan
    assert read_plan(tmp_path / "a.waypoints") == plan


def test_speeds_kept_in_plan_and_reported_when_wpl_cannot_hold_them(tmp_path):
    plan = Plan(PLAN.items, HOME, cruise_speed_mps=15.0, hover_speed_mps=0.5)
    write_plan(tmp_path / "a.plan", plan)
    assert read_plan(tmp_path / "a.plan") == plan
    with pytest.warns(UserWarning, match="cruise_speed_mps or hover_speed_mps"):
        write_plan(tmp_path / "a.waypoints", plan)
    assert read_plan(tmp_path / "a.waypoints") == Plan(PLAN.items, HOME)


def test_written_plan_has_the_keys_qgc_reads(tmp_path):
    write_qgc_plan(tmp_path / "a.plan", PLAN)
    document = json.loads((tmp_path / "a.plan").read_text())
    assert (document["fileType"], document["version"], document["groundStation"]) == ("Plan", 1, "QGroundControl")
    assert document["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert document["rallyPoints"] == {"points": [], "version": 2}
    mission = document["mission"]
    assert (mission["version"], mission["firmwareType"], mission["vehicleType"]) == (2, 12, 2)
    assert mission["plannedHomePosition"] == list(HOME)
    first_wp = mission["items"][1]
    assert first_wp == {"type": "SimpleItem", "autoContinue": True, "command": 16, "doJumpId": 2, "frame": 3,
                        "params": [0, 0.3, 0, None, 47.397751, 8.5456073, 1], "AltitudeMode": 1, "Altitude": 1,
                        "AMSLAltAboveTerrain": None}
    assert [item["doJumpId"] for item in mission["items"]] == [1, 2, 3, 4, 5, 6]
    assert "AltitudeMode" not in mission["items"][0]  # DO_CHANGE_SPEED has no altitude in QGC's editor
    assert mission["items"][5]["AltitudeMode"] == 2  # MAV_FRAME_GLOBAL is QGC's "absolute"


# A plan laid out the way QGroundControl 4.x saves one: takeoff, a waypoint QGC computed from terrain
# (AltitudeMode 3: the AMSL altitude in params[6], frame GLOBAL), a speed change, RTL.
QGC_SAVED_PLAN = {
    "fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
    "geoFence": {"circles": [], "polygons": [], "version": 2},
    "rallyPoints": {"points": [], "version": 2},
    "mission": {
        "cruiseSpeed": 15, "firmwareType": 12, "globalPlanAltitudeMode": 0, "hoverSpeed": 5, "vehicleType": 2,
        "version": 2, "plannedHomePosition": [47.3977419, 8.5455938, 488.1],
        "items": [
            {"AMSLAltAboveTerrain": None, "Altitude": 10, "AltitudeMode": 1, "autoContinue": True, "command": 22,
             "doJumpId": 1, "frame": 3, "params": [0, 0, 0, None, 47.3977507, 8.5456074, 10], "type": "SimpleItem"},
            {"AMSLAltAboveTerrain": 512.5, "Altitude": 20, "AltitudeMode": 3, "autoContinue": True, "command": 16,
             "doJumpId": 2, "frame": 0, "params": [0, 0, 0, None, 47.3989913, 8.5462145, 512.5],
             "type": "SimpleItem"},
            {"autoContinue": True, "command": 178, "doJumpId": 3, "frame": 2, "params": [1, 3, -1, 0, 0, 0, 0],
             "type": "SimpleItem"},
            {"autoContinue": True, "command": 20, "doJumpId": 4, "frame": 2, "params": [0, 0, 0, 0, 0, 0, 0],
             "type": "SimpleItem"},
        ],
    },
}


def test_reads_a_plan_as_qgc_saves_it(tmp_path):
    (tmp_path / "qgc.plan").write_text(json.dumps(QGC_SAVED_PLAN, indent=4))
    plan = read_plan(tmp_path / "qgc.plan")
    assert plan.home == (47.3977419, 8.5455938, 488.1)
    assert (plan.cruise_speed_mps, plan.hover_speed_mps) == (15.0, 5.0)
    assert plan.items[0] == PlanItem(22, 3, (0.0, 0.0, 0.0, NAN), 47.3977507, 8.5456074, 10.0)
    assert plan.items[1] == PlanItem(16, 0, (0.0, 0.0, 0.0, NAN), 47.3989913, 8.5462145, 512.5)  # what QGC uploads
    assert plan.items[2] == PlanItem(178, 2, (1.0, 3.0, -1.0, 0.0), 0.0, 0.0, 0.0)
    assert [item.command for item in plan.items] == [22, 16, 178, 20]


def test_do_jump_target_follows_the_doJumpId_as_qgc_resolves_it(tmp_path):
    document = copy.deepcopy(QGC_SAVED_PLAN)
    for item, jump_id in zip(document["mission"]["items"], (10, 20, 30, 40)):
        item["doJumpId"] = jump_id
    document["mission"]["items"].insert(3, {"autoContinue": True, "command": 177, "doJumpId": 35, "frame": 2,
                                            "params": [20, 2, 0, 0, 0, 0, 0], "type": "SimpleItem"})
    (tmp_path / "jump.plan").write_text(json.dumps(document))
    jump = read_plan(tmp_path / "jump.plan").items[3]
    assert jump.command == 177 and jump.params[:2] == (2.0, 2.0)  # doJumpId 20 is the second item


def _mavwp_item(seq, current, frame, command, params, x, y, z, autocontinue=1):
    return mavlink.MAVLink_mission_item_message(1, 1, seq, frame, command, current, autocontinue, *params, x, y, z,
                                                mavlink.MAV_MISSION_TYPE_MISSION)


def test_pymavlink_mavwp_loads_our_waypoints_file(tmp_path):
    # GIVEN our .waypoints file, tab separated as QGC's loader needs (MissionItem::load splits on tabs)
    write_wpl(tmp_path / "ours.waypoints", PLAN)
    assert all(line.count("\t") == 11 for line in (tmp_path / "ours.waypoints").read_text().splitlines()[1:])
    # WHEN MAVProxy's loader (pymavlink.mavwp) reads it
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(tmp_path / "ours.waypoints")) == len(PLAN.items) + 1
    # THEN item 0 is the home and items 1..N are ours, field for field
    home = loader.wp(0)
    assert (home.seq, home.frame, home.command, home.x, home.y, home.z) == (0, 0, 16, *HOME)
    for seq, item in enumerate(PLAN.items, start=1):
        wp = loader.wp(seq)
        assert (wp.seq, wp.frame, wp.command, wp.autocontinue) == (seq, item.frame, item.command,
                                                                   int(item.autocontinue))
        got = (wp.param1, wp.param2, wp.param3, wp.param4, wp.x, wp.y, wp.z)
        want = (*item.params, item.x, item.y, item.z)
        assert all(a == b or (math.isnan(a) and math.isnan(b)) for a, b in zip(got, want)), (seq, got, want)


def test_reads_a_file_saved_by_pymavlink_mavwp(tmp_path):
    # GIVEN a mission saved by MAVProxy's writer (tab separated, %f: 6 decimals)
    loader = mavwp.MAVWPLoader()
    loader.add(_mavwp_item(0, 1, 0, 16, (0, 0, 0, 0), *HOME))
    loader.add(_mavwp_item(1, 0, 3, 16, (0, 0.3, 0, NAN), 47.397751, 8.545607, 1.0))
    loader.add(_mavwp_item(2, 0, 2, 178, (1, 0.5, -1, 0), 0, 0, 0))
    loader.add(_mavwp_item(3, 0, 1, 16, (0, 0.15, 0, 0), 1.5, -2.25, -3.0, autocontinue=0))
    loader.save(str(tmp_path / "mavproxy.txt"))
    # WHEN we read it THEN the home and the three items come back
    plan = read_plan(tmp_path / "mavproxy.txt")
    assert plan == Plan((PlanItem(16, 3, (0, 0.3, 0, NAN), 47.397751, 8.545607, 1.0),
                         PlanItem(178, 2, (1, 0.5, -1, 0), 0, 0, 0),
                         PlanItem(16, 1, (0, 0.15, 0, 0), 1.5, -2.25, -3.0, autocontinue=False)), HOME)


def test_wpl_with_spaces_comments_and_blank_lines_reads(tmp_path):
    (tmp_path / "spaced.waypoints").write_text(
        "QGC WPL 110\n# home\n0 1 0 16 0 0 0 0 47.397742 8.545594 488 1\n\n"
        "1   0  3  16  0 0.3 0 nan 47.3977510 8.5456073 1 1\n")
    assert read_plan(tmp_path / "spaced.waypoints") == Plan(
        (PlanItem(16, 3, (0, 0.3, 0, NAN), 47.397751, 8.5456073, 1.0),), HOME)


def test_format_is_detected_by_content_not_extension(tmp_path):
    write_qgc_plan(tmp_path / "a.plan", PLAN)
    (tmp_path / "really_json.txt").write_text((tmp_path / "a.plan").read_text())
    assert read_plan(tmp_path / "really_json.txt") == PLAN


def _plan_file(tmp_path, edit) -> str:
    document = copy.deepcopy(QGC_SAVED_PLAN)
    edit(document)
    path = tmp_path / "bad.plan"
    path.write_text(json.dumps(document))
    return path


def _items(document):
    return document["mission"]["items"]


BAD_PLANS = {
    "wrong fileType": (lambda d: d.update(fileType="Mission"), "fileType: 'Mission'"),
    "plan version": (lambda d: d.update(version=2), "version: version 2 not supported"),
    "no groundStation": (lambda d: d.pop("groundStation"), "groundStation: missing"),
    "no mission": (lambda d: d.pop("mission"), "mission: missing"),
    "mission version": (lambda d: d["mission"].update(version=1), "mission.version: version 1 not supported"),
    "no items": (lambda d: d["mission"].pop("items"), "mission.items: missing"),
    "no firmwareType": (lambda d: d["mission"].pop("firmwareType"), "mission.firmwareType: missing"),
    "speed as string": (lambda d: d["mission"].update(cruiseSpeed="15"), "mission.cruiseSpeed: expected a number"),
    "negative speed": (lambda d: d["mission"].update(hoverSpeed=-1), "mission.hoverSpeed: -1 is not a positive"),
    "home too short": (lambda d: d["mission"].update(plannedHomePosition=[47.0, 8.0]),
                       "mission.plannedHomePosition: expected [lat, lon, alt]"),
    "home half null": (lambda d: d["mission"]["plannedHomePosition"].__setitem__(2, None),
                       "mission.plannedHomePosition[2]: null"),
    "home bad lat": (lambda d: d["mission"]["plannedHomePosition"].__setitem__(0, 91.0),
                     "mission.plannedHomePosition[0]: latitude 91.0 outside"),
    "item not object": (lambda d: _items(d).__setitem__(1, [16]), "mission.items[1]: expected an object, got an array"),
    "command string": (lambda d: _items(d)[1].update(command="16"),
                       "mission.items[1].command: expected an integer, got string '16'"),
    "command bool": (lambda d: _items(d)[1].update(command=True), "mission.items[1].command: expected an integer"),
    "command float": (lambda d: _items(d)[1].update(command=16.5), "mission.items[1].command: expected an integer"),
    "command too big": (lambda d: _items(d)[1].update(command=70000),
                        "mission.items[1].command: 70000 is not a MAV_CMD"),
    "unknown frame": (lambda d: _items(d)[2].update(frame=99), "mission.items[2].frame: 99 is not a MAV_FRAME"),
    "autoContinue int": (lambda d: _items(d)[0].update(autoContinue=1),
                         "mission.items[0].autoContinue: expected true or false"),
    "no params": (lambda d: _items(d)[0].pop("params"), "mission.items[0].params: missing"),
    "six params": (lambda d: _items(d)[0]["params"].pop(), "mission.items[0].params: expected 7 values"),
    "param string": (lambda d: _items(d)[1]["params"].__setitem__(4, "47.39"),
                     "mission.items[1].params[4]: expected a number or null, got string"),
    "bad lat": (lambda d: _items(d)[1]["params"].__setitem__(4, 95.0), "mission.items[1].params[4]: latitude 95.0"),
    "bad lon": (lambda d: _items(d)[1]["params"].__setitem__(5, -181.0),
                "mission.items[1].params[5]: longitude -181.0"),
    "complex item": (lambda d: _items(d).__setitem__(1, {"type": "ComplexItem", "complexItemType": "survey"}),
                     "mission.items[1]: complex item 'survey' not supported"),
    "unknown type": (lambda d: _items(d)[1].update(type="FancyItem"), "mission.items[1].type: unknown item type"),
    "jump to nowhere": (lambda d: _items(d).append({"autoContinue": True, "command": 177, "doJumpId": 5, "frame": 2,
                                                    "params": [9, 1, 0, 0, 0, 0, 0], "type": "SimpleItem"}),
                        "mission.items[4].params[0]: DO_JUMP to doJumpId 9"),
    "two-vertex polygon": (lambda d: d["geoFence"]["polygons"].append({"inclusion": True, "polygon": [[47, 8], [47, 9]],
                                                                       "version": 1}),
                           "geoFence.polygons[0].polygon: 2 vertices; a polygon needs 3 or more"),
    "null vertex": (lambda d: d["geoFence"]["polygons"].append({"inclusion": True,
                                                                "polygon": [[47, 8], [None, 9], [48, 8]], "version": 1}),
                    "geoFence.polygons[0].polygon[1]: null coordinate"),
    "negative radius": (lambda d: d["geoFence"]["circles"].append({"circle": {"center": [47.39, 8.54], "radius": -5},
                                                                   "inclusion": False, "version": 1}),
                        "geoFence.circles[0].circle.radius: -5.0 is not a positive radius"),
    "rally without altitude": (lambda d: d["rallyPoints"]["points"].append([47.39, 8.54]),
                               "rallyPoints.points[0]: expected [lat, lon, alt]"),
    "fence version": (lambda d: d["geoFence"].update(version=1), "geoFence.version: version 1 not supported"),
}


@pytest.mark.parametrize("case", BAD_PLANS)
def test_malformed_plan_is_refused_naming_the_json_path(tmp_path, case):
    edit, expected = BAD_PLANS[case]
    path = _plan_file(tmp_path, edit)
    with pytest.raises(PlanFileError) as refused:
        read_plan(path)
    assert str(refused.value).startswith(f"{path}: ")
    assert expected in str(refused.value)


def test_truncated_and_nonstandard_json_is_refused_with_its_position(tmp_path):
    text = json.dumps(QGC_SAVED_PLAN, indent=4)
    (tmp_path / "cut.plan").write_text(text[: len(text) // 2])
    with pytest.raises(PlanFileError, match=r"cut.plan: line \d+ column \d+: not valid JSON"):
        read_plan(tmp_path / "cut.plan")
    (tmp_path / "nan.plan").write_text(text.replace("null", "NaN", 1))
    with pytest.raises(PlanFileError, match="NaN is not JSON"):
        read_plan(tmp_path / "nan.plan")
    (tmp_path / "list.plan").write_text("[1, 2]")
    with pytest.raises(PlanFileError, match="neither a QGC .plan"):
        read_plan(tmp_path / "list.plan")


GOOD_WPL = ["QGC WPL 110",
            "0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1",
            "1\t0\t3\t16\t0\t0.3\t0\tnan\t47.397751\t8.5456073\t1.0\t1",
            "2\t0\t2\t178\t1\t0.5\t-1\t0\t0\t0\t0\t1"]


def _wpl_file(tmp_path, line_number, text) -> str:
    lines = list(GOOD_WPL)
    lines[line_number - 1] = text
    path = tmp_path / "bad.waypoints"
    path.write_text("\n".join(lines) + "\n")
    return path


BAD_WPL = {
    "header": (1, "QGC WPL 120", "line 1: header 'QGC WPL 120' not supported"),
    "field count": (3, "1\t0\t3\t16\t0\t0.3\t0\tnan\t47.397751\t8.5456073\t1.0", "line 3: expected 12 fields"),
    "seq gap": (3, "2\t0\t3\t16\t0\t0.3\t0\tnan\t47.397751\t8.5456073\t1.0\t1", "line 3: field 'seq': expected 1"),
    "frame text": (3, "1\t0\tthree\t16\t0\t0.3\t0\tnan\t47.397751\t8.5456073\t1.0\t1",
                   "line 3: field 'frame': expected an integer, got 'three'"),
    "frame unknown": (3, "1\t0\t99\t16\t0\t0.3\t0\tnan\t47.397751\t8.5456073\t1.0\t1",
                      "line 3: field 'frame': 99 is not a MAV_FRAME"),
    "command float": (4, "2\t0\t2\t178.0\t1\t0.5\t-1\t0\t0\t0\t0\t1", "line 4: field 'command': expected an integer"),
    "param text": (4, "2\t0\t2\t178\t1\tfast\t-1\t0\t0\t0\t0\t1", "line 4: field 'param2': expected a number"),
    "param inf": (4, "2\t0\t2\t178\tinf\t0.5\t-1\t0\t0\t0\t0\t1", "line 4: field 'param1': inf is not a number"),
    "bad lat": (3, "1\t0\t3\t16\t0\t0.3\t0\tnan\t147.397751\t8.5456073\t1.0\t1", "line 3: field 'x': latitude 147"),
    "autocontinue": (4, "2\t0\t2\t178\t1\t0.5\t-1\t0\t0\t0\t0\t2", "line 4: field 'autocontinue': expected 0 or 1"),
    "home frame": (2, "0\t1\t3\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1", "line 2: field 'frame': the home"),
    "home seq": (2, "1\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1", "line 2: field 'seq': expected 0"),
}


@pytest.mark.parametrize("case", BAD_WPL)
def test_malformed_wpl_is_refused_naming_line_and_field(tmp_path, case):
    line_number, text, expected = BAD_WPL[case]
    path = _wpl_file(tmp_path, line_number, text)
    with pytest.raises(PlanFileError) as refused:
        read_plan(path)
    assert str(refused.value).startswith(f"{path}: ")
    assert expected in str(refused.value)


def test_wpl_without_home_line_and_unreadable_files_are_refused(tmp_path):
    (tmp_path / "empty.waypoints").write_text("QGC WPL 110\n")
    with pytest.raises(PlanFileError, match="no home line"):
        read_plan(tmp_path / "empty.waypoints")
    (tmp_path / "binary.waypoints").write_bytes(b"QGC WPL 110\n\xff\xfe\x00")
    with pytest.raises(PlanFileError, match="not UTF-8"):
        read_plan(tmp_path / "binary.waypoints")
    (tmp_path / "notes.txt").write_text("lat lon alt\n")
    with pytest.raises(PlanFileError, match="line 1: neither"):
        read_plan(tmp_path / "notes.txt")


@pytest.mark.parametrize("plan, expected", [
    (Plan((PlanItem(16, 3, (0, 0, 0, 0), 91.0, 8.0, 1.0),), HOME), "items[0]: field 'x': latitude 91.0"),
    (Plan((PlanItem(16, 99, (0, 0, 0, 0), 1.0, 1.0, 1.0),), HOME), "items[0]: field 'frame'"),
    (Plan((PlanItem(177, 2, (5, 1, 0, 0), 0, 0, 0),), HOME), "items[0]: field 'param1': DO_JUMP target 5.0"),
    (Plan((), (47.0, 200.0, 0.0)), "home: field 'lon_deg'"),
    (Plan((), HOME, cruise_speed_mps=0.0), "cruise_speed_mps: 0.0 is not a positive speed"),
])
def test_plans_either_format_could_not_read_back_are_not_written(tmp_path, plan, expected):
    for name in ("x.plan", "x.waypoints"):
        with pytest.raises(PlanFileError, match=expected.replace("[", r"\[").replace("]", r"\]")):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                write_plan(tmp_path / name, plan)
        assert not (tmp_path / name).exists()


def test_unknown_extension_and_zero_home_in_wpl_are_refused(tmp_path):
    with pytest.raises(PlanFileError, match="unknown plan extension '.kml'"):
        write_plan(tmp_path / "x.kml", PLAN)
    with pytest.raises(PlanFileError, match="reads back as 'no home'"):
        write_wpl(tmp_path / "x.waypoints", Plan((), (0.0, 0.0, 10.0)))


EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _make_examples():
    spec = importlib.util.spec_from_file_location("make_examples", EXAMPLES / "make_examples.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _neu_m(item: PlanItem, home) -> tuple[float, float, float]:
    north, east, down = pymap3d.geodetic2ned(item.x, item.y, home[2] + item.z, *home)
    return north, east, -down


@pytest.mark.parametrize("name", ["paper_waypoints", "figure_eight"])
def test_committed_examples_are_what_make_examples_writes_in_both_formats(tmp_path, name):
    plan = getattr(_make_examples(), name)()
    assert read_plan(EXAMPLES / f"{name}.plan") == plan
    assert read_plan(EXAMPLES / f"{name}.waypoints") == plan
    write_plan(tmp_path / f"{name}.plan", plan)
    assert (tmp_path / f"{name}.plan").read_text() == (EXAMPLES / f"{name}.plan").read_text()


def test_paper_waypoints_example_is_the_papers_points_from_px4_default_home():
    plan = read_plan(EXAMPLES / "paper_waypoints.plan")
    assert plan.home == (47.397742, 8.545594, 488.0)
    assert {(item.command, item.frame, item.params[:3]) for item in plan.items} == {(16, 3, (0.0, 0.3, 0.0))}
    assert all(math.isnan(item.params[3]) for item in plan.items)
    for item, expected in zip(plan.items, [(1, 1, 1), (1, 2, 2), (2, 2, 1), (2, 3, 2)], strict=True):
        assert _neu_m(item, plan.home) == pytest.approx(expected, abs=0.02)  # 1e-7 deg is about 1 cm


def test_figure_eight_example_is_one_closed_lap_of_the_lissajous_after_a_speed_change():
    plan = read_plan(EXAMPLES / "figure_eight.plan")
    assert plan.items[0] == PlanItem(178, 2, (1.0, 0.5, -1.0, 0.0), 0.0, 0.0, 0.0)  # ground speed 0.5 m/s
    lap = plan.items[1:]
    assert len(lap) == 25 and lap[0] == lap[-1]
    for k, item in enumerate(lap):
        phase = 2 * math.pi * k / 24
        assert (item.command, item.frame, item.params[:3]) == (16, 3, (0.0, 0.15, 0.0))
        assert _neu_m(item, plan.home) == pytest.approx((math.sin(phase), 0.5 * math.sin(2 * phase), 1.0), abs=0.02)


def test_a_plans_geofence_and_rally_points_round_trip_as_qgcs_upload_items(tmp_path):
    from gcs_scripts.plan_files import fence_circle, fence_polygon, fence_return_point, rally_point
    document = json.loads(json.dumps(QGC_SAVED_PLAN))
    square = [[47.398, 8.545], [47.398, 8.547], [47.396, 8.547], [47.396, 8.545]]
    document["geoFence"] = {"circles": [{"circle": {"center": [47.3975, 8.546], "radius": 25.5}, "inclusion": False,
                                         "version": 1}],
                            "polygons": [{"inclusion": True, "polygon": square, "version": 1},
                                         {"inclusion": False, "polygon": square[:3], "version": 1}],
                            "breachReturn": [47.397, 8.5455, 15], "version": 2}
    document["rallyPoints"] = {"points": [[47.3972, 8.5461, 12.5], [47.3981, 8.5449, 20]], "version": 2}
    path = tmp_path / "fenced.plan"
    path.write_text(json.dumps(document))
    plan = read_plan(path)
    # THEN the items are the ones QGC uploads: polygons vertex by vertex, then circles, then the return point
    assert plan.fence == (*fence_polygon([tuple(v) for v in square], True),
                          *fence_polygon([tuple(v) for v in square[:3]], False),
                          fence_circle(47.3975, 8.546, 25.5, False), fence_return_point(47.397, 8.5455, 15.0))
    assert plan.fence[0].frame == mavlink.MAV_FRAME_GLOBAL and plan.fence[0].params[0] == 4.0
    assert plan.rally == (rally_point(47.3972, 8.5461, 12.5), rally_point(47.3981, 8.5449, 20.0))
    # AND writing it gives the same shapes back
    write_plan(tmp_path / "again.plan", plan)
    again = json.loads((tmp_path / "again.plan").read_text())
    assert again["geoFence"] == document["geoFence"] and again["rallyPoints"] == document["rallyPoints"]
    assert read_plan(tmp_path / "again.plan") == plan
    # AND a WPL, which holds the mission only, refuses it rather than dropping it
    with pytest.raises(PlanFileError, match="holds the mission only"):
        write_plan(tmp_path / "fenced.waypoints", plan)
