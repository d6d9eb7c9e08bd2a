"""A scenario's report as JUnit XML, the results format every CI reads (GitHub Actions, GitLab, Jenkins).

One <testsuite> per scenario; one <testcase> per check (a failed one has a <failure> whose message
gives the measured and expected values); a flight that could not be flown or judged (the report's
`error`) is one more testcase, "flight", with an <error>. The scenario's file and vehicle are
<properties>. The suite's time is the run's seconds on the clock the ground station's waits count
(gcs_clock.now_s: the wall's; the vehicle's simulated time on a stepped connection). Written beside
report.json as report.xml.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

JUNIT_NAME = "report.xml"


def junit_tree(report: dict, wall_time_s: float) -> ET.ElementTree:
    checks = report.get("checks", [])
    error = report.get("error")
    failures = sum(not c["passed"] for c in checks)
    suites = ET.Element("testsuites", name="slidequad-gcs test")
    suite = ET.SubElement(suites, "testsuite", name=str(report["scenario"]), tests=str(len(checks) + bool(error)),
                          failures=str(failures), errors=str(int(bool(error))), skipped="0", time=f"{wall_time_s:.3f}")
    properties = ET.SubElement(suite, "properties")
    for name in ("file", "vehicle"):
        ET.SubElement(properties, "property", name=name, value=str(report.get(name)))
    classname = f"scenario.{report['scenario']}"
    for check in checks:
        case = ET.SubElement(suite, "testcase", classname=classname, name=str(check["check"]), time="0")
        if not check["passed"]:
            failure = ET.SubElement(case, "failure", type="check failed",
                                    message=f"measured {check['measured']}, expected {check['expected']}")
            failure.text = f"{check['check']}: measured {check['measured']!r}, expected {check['expected']!r}"
    if error:
        case = ET.SubElement(suite, "testcase", classname=classname, name="flight", time=f"{wall_time_s:.3f}")
        ET.SubElement(case, "error", type="flight error", message=str(error)).text = str(error)
    for warning in report.get("warnings", []):
        ET.SubElement(suite, "system-err").text = str(warning)
    ET.indent(suites)
    return ET.ElementTree(suites)


def write_junit(report: dict, out_dir: Path, wall_time_s: float) -> Path:
    path = out_dir / JUNIT_NAME
    junit_tree(report, wall_time_s).write(path, encoding="utf-8", xml_declaration=True)
    return path
