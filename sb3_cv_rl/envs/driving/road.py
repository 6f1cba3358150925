"""Road network of the driving world: lanes with exact centre lines, intersections, kerbs, buildings.

A town is a graph of nodes (intersections, corners) joined by two-lane roads, one lane each way,
right-hand traffic. Every lane is a polyline with the exact heading at each point: roads are
straight, and the connector lanes that cross a node are circular arcs tangent to the lanes they
join (or straight lines), so lateral distances and heading errors measured against them are exact
up to the arc sampling (0.25 m, under 2 mm of sagitta).

Coordinates are metres, x east, y north, headings in radians counter-clockwise from +x.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from sb3_cv_rl.envs.driving.geometry import wrap_angle

LANE_WIDTH = 3.5  # [m]
SIDEWALK_WIDTH = 3.0  # [m] between the kerb and the nearest building
ARC_STEP = 0.25  # [m] sampling of curved lanes
CONFLICT_DISTANCE = 3.0  # [m] connectors whose centre lines come this close cannot be used at once


@dataclass
class Lane:
    """One lane: a centre line with headings, the lanes it leads to, and where it is.

    :param index: position in :attr:`RoadNetwork.lanes`.
    :param points: (M, 2) centre-line points.
    :param headings: (M,) exact heading of the centre line at each point.
    :param node: for a connector, the node it crosses; for a road lane, the node it ends at.
    :param is_connector: True for the lanes inside intersections and corners.
    """

    index: int
    points: np.ndarray
    headings: np.ndarray
    node: int
    is_connector: bool
    successors: list[int] = field(default_factory=list)
    predecessors: list[int] = field(default_factory=list)
    turn: float = 0.0  # [rad] heading change along the lane (connectors)
    radius: float = math.inf  # [m] of the arc, inf when straight

    def __post_init__(self) -> None:
        steps = np.hypot(*np.diff(self.points, axis=0).T)
        self.s = np.concatenate([[0.0], np.cumsum(steps)])
        self.length = float(self.s[-1])

    @property
    def speed_limit(self) -> float:
        """[m/s] a comfortable speed on this lane (lateral acceleration about 2.5 m/s^2)."""
        return min(30.0, math.sqrt(2.5 * self.radius)) if math.isfinite(self.radius) else 30.0


@dataclass
class Crosswalk:
    """A pedestrian crossing over both lanes of a road.

    :param start: (2,) one end, on a sidewalk.
    :param end: (2,) the other end.
    :param lane_s: lane index -> s of the crossing's centre on that lane.
    """

    start: np.ndarray
    end: np.ndarray
    lane_s: dict[int, float]


class RoadNetwork:
    """Lanes, kerbs, buildings and crossings of one town, built from a graph of nodes and roads.

    :param nodes: (K, 2) node positions.
    :param edges: pairs of node indices joined by a two-lane road.
    :param cut: (K,) distance from each node's centre at which its roads end and its connector
        lanes begin: about 7 m for intersections, more at corners, which makes them curves.
    :param name: the town's name.
    """

    def __init__(
        self, nodes: np.ndarray, edges: list[tuple[int, int]], cut: np.ndarray, name: str = "custom"
    ) -> None:
        self.name = name
        self.nodes = np.asarray(nodes, dtype=np.float64)
        self.edges = list(edges)
        self.cut = np.asarray(cut, dtype=np.float64)
        self.lane_width = LANE_WIDTH
        self.lanes: list[Lane] = []
        self.road_lanes: list[int] = []
        self.kerbs: list[np.ndarray] = []
        self.centre_lines: list[np.ndarray] = []
        self._build_lanes()
        self._build_kerbs()
        self._build_conflicts()
        self.crosswalks = self._build_crosswalks()
        lo = self.nodes.min(axis=0) - 30.0
        hi = self.nodes.max(axis=0) + 30.0
        self.bounds = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        self.buildings = self._place_buildings()
        self._build_lookup()

    # ------------------------------------------------------------------ construction
    def _add_lane(self, points: np.ndarray, headings: np.ndarray, node: int, connector: bool,
                  **extra: Any) -> int:
        lane = Lane(len(self.lanes), points, headings, node, connector, **extra)
        self.lanes.append(lane)
        return lane.index

    def _build_lanes(self) -> None:
        half = self.lane_width / 2
        self.incoming: dict[int, list[int]] = {k: [] for k in range(len(self.nodes))}
        self.outgoing: dict[int, list[int]] = {k: [] for k in range(len(self.nodes))}
        reverse: dict[int, int] = {}
        for a, b in self.edges:
            pa, pb = self.nodes[a], self.nodes[b]
            length = float(np.hypot(*(pb - pa)))
            u = (pb - pa) / length
            start_c, end_c = pa + u * self.cut[a], pb - u * self.cut[b]
            if np.dot(end_c - start_c, u) <= 1.0:
                raise ValueError(f"road {a}-{b} is shorter than its intersections")
            self.centre_lines.append(np.stack([start_c, end_c]))
            pair = []
            for (p, q, n_from, n_to, d) in ((start_c, end_c, a, b, u), (end_c, start_c, b, a, -u)):
                right = np.array([d[1], -d[0]])
                heading = math.atan2(d[1], d[0])
                pts = np.stack([p + right * half, q + right * half])
                index = self._add_lane(pts, np.full(2, heading), n_to, False)
                self.road_lanes.append(index)
                self.incoming[n_to].append(index)
                self.outgoing[n_from].append(index)
                pair.append(index)
            reverse[pair[0]], reverse[pair[1]] = pair[1], pair[0]
        self.reverse = reverse
        self.rightmost_connector: dict[int, int] = {}
        for node in range(len(self.nodes)):
            for lane_in in self.incoming[node]:
                best, best_turn = -1, math.inf
                for lane_out in self.outgoing[node]:
                    if reverse[lane_in] == lane_out:
                        continue  # no U-turns
                    index, turn = self._connect(lane_in, lane_out, node)
                    if turn < best_turn:
                        best, best_turn = index, turn
                if best >= 0:
                    self.rightmost_connector[lane_in] = best
                else:  # a dead end: let the lane lead to its own reverse (not used by our towns)
                    raise ValueError(f"node {node} is a dead end")

    def _connect(self, lane_in: int, lane_out: int, node: int) -> tuple[int, float]:
        a, b = self.lanes[lane_in], self.lanes[lane_out]
        p0, h0 = a.points[-1], float(a.headings[-1])
        p1, h1 = b.points[0], float(b.headings[0])
        turn = float(wrap_angle(h1 - h0))
        if abs(turn) < 1e-6:
            points, headings, radius = np.stack([p0, p1]), np.full(2, h0), math.inf
        else:
            chord = float(np.hypot(*(p1 - p0)))
            radius = chord / (2 * abs(math.sin(turn / 2)))
            side = 1.0 if turn > 0 else -1.0
            centre = p0 + side * radius * np.array([-math.sin(h0), math.cos(h0)])
            n = max(2, int(math.ceil(radius * abs(turn) / ARC_STEP)) + 1)
            headings = h0 + np.linspace(0.0, turn, n)
            phi = headings - side * math.pi / 2
            points = centre + radius * np.stack([np.cos(phi), np.sin(phi)], axis=1)
            points[0], points[-1] = p0, p1
        index = self._add_lane(points, headings, node, True, turn=turn, radius=radius)
        a.successors.append(index)
        self.lanes[index].predecessors.append(lane_in)
        self.lanes[index].successors.append(lane_out)
        b.predecessors.append(index)
        return index, turn

    def _build_kerbs(self) -> None:
        half = self.lane_width / 2
        for index in self.road_lanes:
            self.kerbs.append(self.lane_edge(index, half))
        for index in self.rightmost_connector.values():
            edge = self.lane_edge(index, half)
            # kerbs need no 0.25 m sampling: about 1 m chords keep them within 1 cm of the arc
            step = max(1, int(round(1.0 / ARC_STEP)))
            keep = np.unique(np.r_[np.arange(0, len(edge), step), len(edge) - 1])
            self.kerbs.append(edge[keep])

    def lane_edge(self, index: int, offset: float) -> np.ndarray:
        """Points of a lane's centre line moved ``offset`` metres to its right."""
        lane = self.lanes[index]
        right = np.stack([np.sin(lane.headings), -np.cos(lane.headings)], axis=1)
        return lane.points + offset * right

    def _build_conflicts(self) -> None:
        """connector -> the other connectors of its node whose cars could hit its cars.

        Two connectors conflict when their centre lines come within ``CONFLICT_DISTANCE`` (they
        cross or merge), unless they leave the same lane: cars on those follow one another.
        """
        self.conflicts: dict[int, frozenset[int]] = {}
        by_node: dict[int, list[int]] = {}
        for lane in self.lanes:
            if lane.is_connector:
                by_node.setdefault(lane.node, []).append(lane.index)
        for connectors in by_node.values():
            dense = {i: _densify(self.lanes[i].points) for i in connectors}
            for i in connectors:
                clash = set()
                for j in connectors:
                    if j == i or self.lanes[j].predecessors == self.lanes[i].predecessors:
                        continue
                    d = np.hypot(*(dense[i][:, None, :] - dense[j][None, :, :]).transpose(2, 0, 1))
                    if d.min() < CONFLICT_DISTANCE:
                        clash.add(j)
                self.conflicts[i] = frozenset(clash)

    def _build_crosswalks(self) -> list[Crosswalk]:
        degree = np.zeros(len(self.nodes), dtype=int)
        for a, b in self.edges:
            degree[a] += 1
            degree[b] += 1
        crosswalks = []
        half_span = self.lane_width + 1.5
        for k, (a, b) in enumerate(self.edges):
            forward, backward = self.road_lanes[2 * k], self.road_lanes[2 * k + 1]
            start_c, end_c = self.centre_lines[k]
            length = float(np.hypot(*(end_c - start_c)))
            u = (end_c - start_c) / length
            right = np.array([u[1], -u[0]])
            places = [d for node, d in ((a, 2.5), (b, length - 2.5)) if degree[node] >= 3]
            if degree.max() < 3:
                places = [length / 2]
            for d in places:
                centre = start_c + u * d
                crosswalks.append(Crosswalk(
                    start=centre + right * half_span, end=centre - right * half_span,
                    lane_s={forward: d, backward: length - d},
                ))
        return crosswalks

    def road_polygons(self) -> list[np.ndarray]:
        """One polygon per lane (both edges), whose union is the drivable surface."""
        half = self.lane_width / 2
        polygons = []
        for lane in self.lanes:
            polygons.append(np.concatenate([self.lane_edge(lane.index, -half),
                                            self.lane_edge(lane.index, half)[::-1]]))
        # intersections: the area inside the kerbs that go round the node
        for node in range(len(self.nodes)):
            if len(self.incoming[node]) < 3:
                continue
            kerbs = [self.lane_edge(self.rightmost_connector[lane], half) for lane in self.incoming[node]]
            centre = self.nodes[node]
            angle = [math.atan2(*(k[len(k) // 2] - centre)[::-1]) for k in kerbs]
            polygons.append(np.concatenate([kerbs[i] for i in np.argsort(angle)]))
        return polygons

    def _place_buildings(self) -> list[np.ndarray]:
        """Boxes on a lattice, kept where they stay a sidewalk away from every road (no randomness)."""
        x0, y0, x1, y1 = self.bounds
        res = 1.0
        width, height = int(math.ceil((x1 - x0) / res)), int(math.ceil((y1 - y0) / res))
        mask = np.zeros((height, width), np.uint8)
        pad = SIDEWALK_WIDTH + 0.5
        for poly in self.road_polygons():
            pts = np.stack([(poly[:, 0] - x0) / res, (y1 - poly[:, 1]) / res], axis=1)
            cv2.fillPoly(mask, [np.round(pts).astype(np.int32)], 255)
        size = int(2 * pad / res) + 1
        near_road = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)))
        integral = cv2.integral(near_road // 255)
        buildings = []
        pitch, side = 16.0, 12.0
        for gx in np.arange(x0 + 4.0, x1 - side - 4.0, pitch):
            for gy in np.arange(y0 + 4.0, y1 - side - 4.0, pitch):
                h = 0.5 + 0.5 * math.sin(12.9898 * gx + 78.233 * gy)  # a fixed hash for variety
                w_box, h_box = side * (0.75 + 0.25 * h), side * (1.0 - 0.2 * h)
                c0, r0 = int((gx - x0) / res), int((y1 - gy - h_box) / res)
                c1, r1 = int((gx + w_box - x0) / res) + 1, int((y1 - gy) / res) + 1
                if integral[r1, c1] - integral[r0, c1] - integral[r1, c0] + integral[r0, c0] == 0:
                    buildings.append(np.array([[gx, gy], [gx + w_box, gy],
                                               [gx + w_box, gy + h_box], [gx, gy + h_box]]))
        return buildings

    def building_heights(self) -> np.ndarray:
        """[m] height of each building, a fixed function of its place."""
        heights = [8.0 + 10.0 * (0.5 + 0.5 * math.sin(3.1 * b[0, 0] + 1.7 * b[0, 1]))
                   for b in self.buildings]
        return np.asarray(heights)

    def _build_lookup(self) -> None:
        """Flat arrays of all lanes' points, so that many (lane, s) pairs map to poses at once."""
        self.lane_lengths = np.array([lane.length for lane in self.lanes])
        self.lane_offsets = np.concatenate([[0.0], np.cumsum(self.lane_lengths)[:-1]])
        self.lane_first_point = np.cumsum([0] + [len(lane.points) for lane in self.lanes])[:-1]
        self.lane_last_point = self.lane_first_point + np.array([len(lane.points) for lane in self.lanes]) - 1
        self.flat_points = np.concatenate([lane.points for lane in self.lanes])
        self.flat_headings = np.concatenate([lane.headings for lane in self.lanes])
        self.flat_s = np.concatenate([lane.s + off for lane, off in zip(self.lanes, self.lane_offsets)])
        n = len(self.lanes)
        self.successor_matrix = np.zeros((n, n), dtype=bool)
        for lane in self.lanes:
            self.successor_matrix[lane.index, lane.successors] = True
        self.is_connector = np.array([lane.is_connector for lane in self.lanes])
        # per lane, plain Python lists for the traffic's loops over a few cars: its length, for a
        # connector the one lane it leads to / comes from (road lanes: -1), its successors, its
        # comfortable speed, and whether it is a road lane (not a connector)
        self.lane_length_list = self.lane_lengths.tolist()
        self.connector_exits = [lane.successors[0] if lane.is_connector else -1 for lane in self.lanes]
        self.connector_entries = [lane.predecessors[0] if lane.is_connector else -1 for lane in self.lanes]
        self.successor_sets = [frozenset(lane.successors) for lane in self.lanes]
        self.speed_limits = [lane.speed_limit for lane in self.lanes]
        self.is_road_lane = [not lane.is_connector for lane in self.lanes]
        # per point i of flat_points (up to the last): x, y, heading, s, the step's length (at least
        # 1e-12), and the step to point i + 1 in x, y and heading (wrapped)
        p, h, fs = self.flat_points, self.flat_headings, self.flat_s
        self._point_table = np.zeros((len(p), 8))
        self._point_table[:, :2], self._point_table[:, 2], self._point_table[:, 3] = p, h, fs
        self._point_table[:-1, 4] = np.maximum(fs[1:] - fs[:-1], 1e-12)
        self._point_table[-1, 4] = 1.0
        self._point_table[:-1, 5:7] = p[1:] - p[:-1]
        self._point_table[:-1, 7] = wrap_angle(h[1:] - h[:-1])

    # ------------------------------------------------------------------ queries
    def poses(self, lanes: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, y and heading of points ``s`` metres along lanes ``lanes`` (arrays of equal length)."""
        poses = self.pose_array(lanes, s)
        return poses[:, 0], poses[:, 1], poses[:, 2]

    def pose_array(self, lanes: np.ndarray, s: np.ndarray) -> np.ndarray:
        """(N, 3) x, y, heading of points ``s`` metres along lanes ``lanes``: :meth:`poses` as
        one array, in a few numpy calls (one row of :attr:`_point_table` per point)."""
        s = np.minimum(np.maximum(s, 0.0), self.lane_lengths[lanes])
        g = self.lane_offsets[lanes] + s
        i = self.flat_s.searchsorted(g, side="right") - 1
        i = np.minimum(np.maximum(i, self.lane_first_point[lanes]), self.lane_last_point[lanes] - 1)
        row = self._point_table.take(i, axis=0)
        t = (g - row[:, 3]) / row[:, 4]
        return row[:, :3] + t[:, None] * row[:, 5:8]

    def static_segments(self) -> tuple[np.ndarray, np.ndarray]:
        """All kerb and building wall segments as (S, 4) [x0, y0, x1, y1] and their kinds
        (0 kerb, 1 building)."""
        segs, kinds = [], []
        for kerb in self.kerbs:
            segs.append(np.concatenate([kerb[:-1], kerb[1:]], axis=1))
            kinds.append(np.zeros(len(kerb) - 1, dtype=np.int8))
        for box in self.buildings:
            segs.append(np.concatenate([box, np.roll(box, -1, axis=0)], axis=1))
            kinds.append(np.ones(4, dtype=np.int8))
        return np.concatenate(segs), np.concatenate(kinds)


def _densify(points: np.ndarray, step: float = 0.5) -> np.ndarray:
    out = [points[:1]]
    for p, q in zip(points[:-1], points[1:]):
        n = max(1, int(math.ceil(np.hypot(*(q - p)) / step)))
        out.append(p + (q - p) * np.linspace(0, 1, n + 1)[1:, None])
    return np.concatenate(out)


# ---------------------------------------------------------------------- towns
@functools.cache
def grid_town() -> RoadNetwork:
    """The default town (what ``Town03`` means here): a 4 x 4 grid of two-lane roads, 70 m blocks,
    4-way and T intersections (kerb corners of 5.5 m radius), curved corners; about 270 m across
    with its buildings."""
    spacing, n = 70.0, 4
    nodes = np.array([[i * spacing, j * spacing] for j in range(n) for i in range(n)])
    edges = []
    for j in range(n):
        for i in range(n):
            k = j * n + i
            if i + 1 < n:
                edges.append((k, k + 1))
            if j + 1 < n:
                edges.append((k, k + n))
    corners = {0, n - 1, n * (n - 1), n * n - 1}
    cut = np.array([16.0 if k in corners else 9.0 for k in range(len(nodes))])
    return RoadNetwork(nodes, edges, cut, name="grid")


@functools.cache
def loop_town() -> RoadNetwork:
    """A closed circuit with curves of several radii and no intersections (the easy map)."""
    nodes = np.array([[0, 0], [110, -10], [170, 30], [180, 100], [130, 150], [60, 130],
                      [10, 160], [-40, 100]], dtype=np.float64)
    return _ring(nodes, "loop")


def random_town(rng: np.random.Generator) -> RoadNetwork:
    """A closed track drawn from ``rng``: a star-shaped polygon of 7-10 corners, rounded."""
    while True:
        k = int(rng.integers(7, 11))
        angles = (np.arange(k) + rng.uniform(-0.3, 0.3, k)) * (2 * math.pi / k)
        radii = rng.uniform(60.0, 110.0, k)
        nodes = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
        try:
            return _ring(nodes, "random")
        except ValueError:
            continue  # a corner too sharp for its roads: draw again


def _ring(nodes: np.ndarray, name: str) -> RoadNetwork:
    k = len(nodes)
    edges = [(i, (i + 1) % k) for i in range(k)]
    lengths = np.hypot(*(nodes - np.roll(nodes, -1, axis=0)).T)
    shortest_adjacent = np.minimum(lengths, np.roll(lengths, 1))
    cut = np.minimum(22.0, 0.4 * shortest_adjacent)
    for i in range(k):  # a corner must turn by less than 120 deg and leave a real arc radius
        a, b = nodes[i] - nodes[i - 1], nodes[(i + 1) % k] - nodes[i]
        turn = abs(float(wrap_angle(math.atan2(b[1], b[0]) - math.atan2(a[1], a[0]))))
        if turn > math.radians(120) or cut[i] / math.tan(max(turn, 1e-3) / 2) < 2 * LANE_WIDTH:
            raise ValueError("corner too sharp")
    return RoadNetwork(nodes, edges, cut, name=name)


def build_town(name: str, rng: np.random.Generator) -> RoadNetwork:
    """The town called ``name`` (``grid``, ``loop`` or ``random``; ``random`` draws from ``rng``)."""
    if name == "grid":
        return grid_town()
    if name == "loop":
        return loop_town()
    if name == "random":
        return random_town(rng)
    raise ValueError(f"unknown town {name!r}; valid: grid, loop, random")
