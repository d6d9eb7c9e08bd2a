"""A scenario report as JUnit XML: what a CI shows is what report.json says, check by check."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from gcs_scripts.junit_report import write_junit

REPORT = {"scenario": "paper_waypoints", "file": "examples/scenarios/paper_waypoints.toml", "vehicle": 2,
          "passed": False, "error": None, "warnings": ["could not restore MPC_XY_CRUISE: no PARAM_VALUE"],
          "checks": [{"check": "reached", "expected": [1, 2, 3], "measured": [1, 2, 3], "passed": True},
                     {"check": "max_cross_track_m", "expected": 0.001, "measured": 0.25, "passed": False},
                     {"check": "param SQ_CTRL_MODE set in flight", "expected": 1.0, "measured": 1.0, "passed": True}]}


def _suite(tmp_path, report, wall_time_s=12.5):
    path = write_junit(report, tmp_path, wall_time_s)
    assert path == tmp_path / "report.xml"
    root = ET.parse(path).getroot()
    assert root.tag == "testsuites"
    (suite,) = root.findall("testsuite")
    return suite


def test_every_check_is_a_testcase_and_a_failed_one_says_measured_and_expected(tmp_path):
    suite = _suite(tmp_path, REPORT)
    assert (suite.get("name"), suite.get("tests"), suite.get("failures"), suite.get("errors"), suite.get("time")) \
        == ("paper_waypoints", "3", "1", "0", "12.500")
    cases = suite.findall("testcase")
    assert [c.get("name") for c in cases] == ["reached", "max_cross_track_m", "param SQ_CTRL_MODE set in flight"]
    assert {c.get("classname") for c in cases} == {"scenario.paper_waypoints"}
    assert [c.find("failure") is not None for c in cases] == [False, True, False]
    assert cases[1].find("failure").get("message") == "measured 0.25, expected 0.001"
    properties = {p.get("name"): p.get("value") for p in suite.iter("property")}
    assert properties == {"file": "examples/scenarios/paper_waypoints.toml", "vehicle": "2"}
    assert "could not restore MPC_XY_CRUISE" in suite.find("system-err").text


def test_a_flight_that_could_not_be_flown_is_an_error_testcase(tmp_path):
    suite = _suite(tmp_path, {**REPORT, "checks": [], "warnings": [], "error": "arming refused: DENIED"})
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors")) == ("1", "0", "1")
    (case,) = suite.findall("testcase")
    assert case.get("name") == "flight" and case.find("error").get("message") == "arming refused: DENIED"
