"""Route planner of the ego car, like gym-carla's: a route along lane centres, turns at
intersections drawn from the episode's seed, waypoints ahead, and exact lane-relative errors.
"""

from __future__ import annotations

import bisect
import math

import numpy as np

from sb3_cv_rl.envs.driving.geometry import wrap_angle
from sb3_cv_rl.envs.driving.road import RoadNetwork


class Route:
    """A path along lane centre lines, from a start point for (at least) a given length.

    :param network: the town.
    :param lanes: the lanes of the route, in order, each a successor of the one before.
    :param start_s: [m] where on the first lane the route starts.
    :param length: [m] of the route (the lanes may reach further, for waypoints past the end).
    """

    def __init__(self, network: RoadNetwork, lanes: list[int], start_s: float, length: float) -> None:
        self.network = network
        self.lanes = lanes
        self.length = length
        points: list[np.ndarray] = []
        headings: list[np.ndarray] = []
        lane_s: list[np.ndarray] = []
        position: list[np.ndarray] = []
        for k, index in enumerate(lanes):
            lane = network.lanes[index]
            keep = np.arange(len(lane.points)) if k == 0 else np.arange(1, len(lane.points))
            if k == 0:
                keep = keep[lane.s > start_s]
                x, y, h = network.poses(np.array([index]), np.array([start_s]))
                points.append(np.array([[x[0], y[0]]]))
                headings.append(h)
                lane_s.append(np.array([start_s]))
                position.append(np.array([0]))
            points.append(lane.points[keep])
            headings.append(lane.headings[keep])
            lane_s.append(lane.s[keep])
            position.append(np.full(len(keep), k))
        self.points = np.concatenate(points)
        self.headings = np.concatenate(headings)
        self.lane_s_of_point = np.concatenate(lane_s)
        self.position_of_point = np.concatenate(position).astype(np.int64)  # index in ``lanes``
        steps = np.hypot(*np.diff(self.points, axis=0).T)
        self.s = np.concatenate([[0.0], np.cumsum(steps)])
        # route progress at s = 0 of each of its lanes (the first lane starts before the route)
        first = np.searchsorted(self.position_of_point, np.arange(len(lanes)))
        self.lane_offsets: list[float] = (self.s[first] - self.lane_s_of_point[first]).tolist()
        # per segment, for fast projections of one point
        self._s_list = self.s.tolist()
        self._ax, self._ay = self.points[:-1, 0].copy(), self.points[:-1, 1].copy()
        self._ex, self._ey = np.diff(self.points[:, 0]), np.diff(self.points[:, 1])
        self._inv_len2 = 1.0 / np.maximum(self._ex**2 + self._ey**2, 1e-12)
        self._inv_step = 1.0 / np.maximum(steps, 1e-12)
        self._step_vectors = np.diff(self.points, axis=0)
        self._segments_plain = (self._ax.tolist(), self._ay.tolist(), self._ex.tolist(),
                                self._ey.tolist(), self._inv_len2.tolist())
        self._headings_list = self.headings.tolist()
        self._waypoint_tables: dict[float, np.ndarray] = {}

    @classmethod
    def plan(cls, network: RoadNetwork, lane: int, s: float, length: float,
             rng: np.random.Generator) -> Route:
        """A route from ``s`` metres along ``lane`` for ``length`` metres (plus 60 m of look-ahead),
        turning at random (uniformly among the ways on) at every node."""
        lanes = [lane]
        total = network.lanes[lane].length - s
        while total < length + 60.0:
            successors = network.lanes[lanes[-1]].successors
            lanes.append(successors[int(rng.integers(len(successors)))] if len(successors) > 1
                         else successors[0])
            total += network.lanes[lanes[-1]].length
        return cls(network, lanes, s, length)


    # ------------------------------------------------------------------ queries
    def project_point(self, x: float, y: float, s_from: float, s_to: float
                      ) -> tuple[float, float, float]:
        """The closest point of the route between ``s_from`` and ``s_to`` to (x, y): its
        progress ``s``, the signed lateral distance (positive to the right of the route, as
        gym-carla's in CARLA's frame) and the route's heading there."""
        i0 = max(bisect.bisect_right(self._s_list, s_from) - 1, 0)
        i1 = min(max(bisect.bisect_left(self._s_list, s_to) + 1, i0 + 1), len(self._s_list) - 1)
        # a dozen segments: plain Python floats
        ax, ay, ex, ey, inv = self._segments_plain
        best, seg, tb, ox, oy = math.inf, i0, 0.0, 0.0, 0.0
        for i in range(i0, i1):
            rx, ry = x - ax[i], y - ay[i]
            t = (rx * ex[i] + ry * ey[i]) * inv[i]
            t = min(max(t, 0.0), 1.0)
            dx, dy = rx - t * ex[i], ry - t * ey[i]
            d2 = dx * dx + dy * dy
            if d2 < best:
                best, seg, tb, ox, oy = d2, i, t, dx, dy
        h0 = self._headings_list[seg]
        heading = h0 + tb * float(wrap_angle(self._headings_list[seg + 1] - h0))
        lateral = ox * math.sin(heading) - oy * math.cos(heading)
        s = self._s_list[seg] + tb * (self._s_list[seg + 1] - self._s_list[seg])
        return s, lateral, heading

    def waypoints(self, s: float, count: int, spacing: float) -> np.ndarray:
        """(count, 3) x, y, heading of the next ``count`` waypoints beyond progress ``s``.

        As gym-carla's planner, waypoints are fixed points of the route, every ``spacing``
        metres (from its start); the ones the car has passed drop out.
        """
        table = self._waypoint_tables.get(spacing)
        if table is None:
            marks = np.arange(0.0, self.s[-1] + spacing, spacing)
            i = np.clip(np.searchsorted(self.s, marks, side="right") - 1, 0, len(self.s) - 2)
            t = np.clip((marks - self.s[i]) * self._inv_step[i], 0.0, 1.0)[:, None]
            table = np.empty((len(marks), 3))
            table[:, :2] = self.points[i] + t * self._step_vectors[i]
            table[:, 2] = self.headings[i]
            # padded with the last point, so that up to 100 (the most max_waypt allows) remain
            table = self._waypoint_tables[spacing] = np.concatenate([table, np.repeat(table[-1:], 100, axis=0)])
        first = min(int(s // spacing) + 1, len(table) - count)
        return table[first:first + count]

    def lane_at(self, s: float) -> tuple[int, float, int]:
        """(lane, s along that lane, the route's lane before it or -1) at route progress ``s``."""
        position = self.position_at(s)
        lane = self.lanes[position]
        lane_s = s - self.lane_offsets[position]
        previous = self.lanes[position - 1] if position > 0 else -1
        return lane, min(max(lane_s, 0.0), self.network.lanes[lane].length), previous

    def next_connector(self, s: float, lanes_ahead: int | None = None) -> int | None:
        """Index in :attr:`lanes` of the first connector lane (an intersection's lane or a
        corner) at or after route progress ``s``, within ``lanes_ahead`` lanes counted from the
        one at ``s`` (None: up to the route's end); None if there is none."""
        lanes, position = self.network.lanes, self.position_at(s)
        end = len(self.lanes) if lanes_ahead is None else min(position + lanes_ahead, len(self.lanes))
        for index in range(position, end):
            if lanes[self.lanes[index]].is_connector:
                return index
        return None

    def position_at(self, s: float) -> int:
        """Index in :attr:`lanes` of the lane at route progress ``s``."""
        i = min(max(bisect.bisect_right(self._s_list, s) - 1, 0), len(self._s_list) - 2)
        return int(self.position_of_point[i + 1])


def heading_error(ego_heading: float, lane_heading: float) -> float:
    """gym-carla's ``delta_yaw``: positive when the car points to the right of its lane (clockwise)."""
    return float(wrap_angle(lane_heading - ego_heading))


__all__ = ["Route", "heading_error"]
