"""`slidequad-gcs upload` / `download` of a .plan with a geofence and rally points, against a real
`slidequad-sitl` of each profile: QGC's Plan-view transactions over a socket, back exactly."""

from __future__ import annotations

import dataclasses
import math

import pytest
from gcs_cli import EXAMPLES, gcs, start_vehicles

from gcs_scripts.plan_files import (fence_circle, fence_polygon, fence_return_point, rally_point, read_plan,
                                    write_plan)


def _close(p: float, q: float) -> bool:
    """Equal to what MISSION_ITEM_INT carries: 1e-7 deg, float32 params, NaN as NaN."""
    return (math.isnan(p) and math.isnan(q)) or math.isclose(p, q, rel_tol=1e-7, abs_tol=2e-7)


def _same(a, b) -> bool:
    return len(a) == len(b) and all(
        (x.command, x.frame) == (y.command, y.frame)
        and all(_close(p, q) for p, q in zip((*x.params, x.x, x.y, x.z), (*y.params, y.x, y.y, y.z)))
        for x, y in zip(a, b))


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_a_plan_with_fence_and_rally_points_goes_up_and_comes_back(sitl_process, tmp_path, profile):
    vehicle = start_vehicles(sitl_process, 1, ("--profile", profile))[0]
    paper = read_plan(EXAMPLES / "paper_waypoints.plan")
    lat, lon, _ = paper.home
    square = [(lat + 0.001, lon - 0.001), (lat + 0.001, lon + 0.001), (lat - 0.001, lon + 0.001),
              (lat - 0.001, lon - 0.001)]
    fence = (*fence_polygon(square, True), *fence_polygon(square[:3], False),
             fence_circle(lat + 0.0005, lon, 12.5, False), fence_return_point(lat, lon + 0.0002, 15.0))
    rally = (rally_point(lat + 0.0003, lon + 0.0003, 10.0), rally_point(lat - 0.0004, lon, 20.0))
    source = tmp_path / "fenced.plan"
    write_plan(source, dataclasses.replace(paper, fence=fence, rally=rally))
    # WHEN the plan is uploaded and downloaded again
    result = gcs("--connect", vehicle.url, "upload", str(source))
    assert result.returncode == 0, result.stderr
    assert f"{len(fence)} fence items and {len(rally)} rally points" in result.stdout
    back = tmp_path / "back.plan"
    result = gcs("--connect", vehicle.url, "download", str(back))
    assert result.returncode == 0, result.stderr
    # THEN the mission, the fence and the rally points are what was sent
    got = read_plan(back)
    assert _same(got.items, paper.items) and _same(got.fence, fence) and _same(got.rally, rally)
    # AND a plan without them clears them (an empty transaction per type, as QGC sends)
    result = gcs("--connect", vehicle.url, "upload", str(EXAMPLES / "paper_waypoints.plan"))
    assert result.returncode == 0, result.stderr
    result = gcs("--connect", vehicle.url, "download", str(back))
    assert result.returncode == 0, result.stderr
    cleared = read_plan(back)
    assert cleared.fence == () and cleared.rally == () and _same(cleared.items, paper.items)
