"""A return path around the geofence: PX4's RTL_DIRECT avoidance planner (a visibility graph and
Dijkstra), in the local north-east frame.

The graph's nodes are the fence's corners moved `margin_m` into the allowed side (an exclusion
polygon grown, an inclusion polygon shrunk, each corner along its mitre; a circle as a regular
polygon of CIRCLE_VERTICES corners around it, an exclusion one drawn outside the circle) and the
destination. Two nodes are joined when the straight leg between them stays inside the fence: it
crosses no polygon's edge, its middle is not breached, and it keeps out of every exclusion circle
and inside every inclusion circle. Dijkstra from the destination gives every node its shortest way
there; the path from the start goes to the reachable node with the least total and follows it.
The legs are checked against the fence itself, the nodes lie `margin_m` off it, so a path hugging
a corner keeps the margin there. PX4 sets the margin to twice NAV_ACC_RAD for a multicopter
(at least 1 m). With the destination in sight of the start the path is just the destination;
with no path at all, None (PX4 then flies straight).
"""

from __future__ import annotations

import heapq
import math
from typing import Sequence

from slidequad_fc.geofence import FenceShapes, Point, distance_to_segment, segments_intersect

CIRCLE_VERTICES = 8  # PX4 kCircleApproxVertices


def _signed_area(vertices: Sequence[Point]) -> float:
    return 0.5 * sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(vertices, (*vertices[1:], vertices[0])))


def offset_polygon(vertices: Sequence[Point], distance_m: float) -> list[Point]:
    """Every corner moved `distance_m` outwards (negative: inwards) along its mitre."""
    outward = 1.0 if _signed_area(vertices) < 0.0 else -1.0  # clockwise in (north, east): left normal points out
    count = len(vertices)
    moved = []
    for i in range(count):
        prev, here, nxt = vertices[i - 1], vertices[i], vertices[(i + 1) % count]
        normals = []
        for a, b in ((prev, here), (here, nxt)):
            dn, de = b[0] - a[0], b[1] - a[1]
            length = math.hypot(dn, de) or 1.0
            normals.append((-de / length * outward, dn / length * outward))
        (n1, e1), (n2, e2) = normals
        cos_half = max(0.2, 1.0 + n1 * n2 + e1 * e2)  # 1 + cos(turn); bounded so a spike stays finite
        moved.append((here[0] + distance_m * (n1 + n2) / cos_half, here[1] + distance_m * (e1 + e2) / cos_half))
    return moved


class FenceRoute:
    """The visibility graph of one fence and margin; `path` per start and destination."""

    def __init__(self, shapes: FenceShapes, margin_m: float):
        self.shapes = shapes
        margin_m = max(margin_m, 1.0)
        nodes: list[Point] = []
        for polygon in shapes.polygons:
            nodes += offset_polygon(polygon.vertices, -margin_m if polygon.inclusion else margin_m)
        for circle in shapes.circles:
            if circle.inclusion:
                radius = circle.radius_m - margin_m
                if radius <= 0.0:
                    continue
            else:
                radius = circle.radius_m / math.cos(math.pi / CIRCLE_VERTICES) + margin_m
            nodes += [(circle.center[0] + radius * math.cos(2 * math.pi * k / CIRCLE_VERTICES),
                       circle.center[1] + radius * math.sin(2 * math.pi * k / CIRCLE_VERTICES))
                      for k in range(CIRCLE_VERTICES)]
        self.nodes = [n for n in nodes if not shapes.breached(n)]
        self._edges = [[j for j in range(len(self.nodes)) if j != i and self.clear(self.nodes[i], self.nodes[j])]
                       for i in range(len(self.nodes))]

    def clear(self, a: Point, b: Point) -> bool:
        """Whether the straight leg a-b stays inside the fence."""
        shapes = self.shapes
        for polygon in shapes.polygons:
            vertices = polygon.vertices
            for k in range(len(vertices)):
                if segments_intersect(a, b, vertices[k - 1], vertices[k]):
                    return False
        for circle in shapes.circles:
            if circle.inclusion:
                continue  # convex: both ends inside keeps the leg inside (checked below)
            if distance_to_segment(circle.center, a, b) < circle.radius_m:
                return False
        middle = (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]))
        return not any(shapes.breached(p) for p in (a, b, middle))

    def path(self, start: Point, destination: Point) -> list[Point] | None:
        """The corners to fly through and the destination, or None when there is no way."""
        if self.clear(start, destination):
            return [destination]
        nodes = self.nodes
        to_goal = [math.inf] * len(nodes)
        following: list[int | None] = [None] * len(nodes)
        queue = []
        for i, node in enumerate(nodes):
            if self.clear(node, destination):
                to_goal[i] = math.dist(node, destination)
                heapq.heappush(queue, (to_goal[i], i))
        while queue:
            cost, i = heapq.heappop(queue)
            if cost > to_goal[i]:
                continue
            for j in self._edges[i]:
                through = cost + math.dist(nodes[i], nodes[j])
                if through < to_goal[j]:
                    to_goal[j], following[j] = through, i
                    heapq.heappush(queue, (through, j))
        best, first = math.inf, None
        for i, node in enumerate(nodes):
            if math.isfinite(to_goal[i]) and self.clear(start, node):
                total = math.dist(start, node) + to_goal[i]
                if total < best:
                    best, first = total, i
        if first is None:
            return None
        route = []
        while first is not None:
            route.append(nodes[first])
            first = following[first]
        return route + [destination]
