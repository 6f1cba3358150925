"""Vehicles: the ego's bicycle model, lane-following traffic (IDM + right of way) and walkers.

Traffic is a set of numpy arrays: each car's lane, its progress ``s`` along it, its speed. Each
step every car takes the acceleration of the Intelligent Driver Model towards the nearest thing
ahead on its path (another car, the ego, a walker on a crossing, or the stop line of an
intersection it may not enter yet). A car may enter an intersection only with a reservation
of its connector lane, granted when no car holds a crossing or merging connector of that
node, so traffic never crashes into itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sb3_cv_rl.envs.driving.geometry import box_corners
from sb3_cv_rl.envs.driving.road import RoadNetwork

# Intelligent Driver Model parameters
#: A car's (ego's and traffic's) outline, and a walker's.
CAR_LENGTH, CAR_WIDTH = 4.5, 2.0  # [m]
WALKER_RADIUS = 0.35  # [m]
IDM_ACCELERATION = 2.0  # [m/s^2] maximum acceleration
IDM_COMFORT_BRAKING = 3.0  # [m/s^2]
IDM_MAX_BRAKING = 9.0  # [m/s^2] the hardest a car can brake
IDM_MIN_GAP = 2.0  # [m] bumper to bumper when stopped
IDM_TIME_GAP = 1.2  # [s]
STOP_LINE = 1.0  # [m] before the end of a lane, where a car without a reservation stops
LOOKAHEAD = 60.0  # [m] beyond which leaders are ignored
WALKER_SPEED = 1.4  # [m/s]
PLAIN_PYTHON_CARS = 24  # up to this many cars, Traffic.step runs in plain Python (faster for a few)


@dataclass
class EgoVehicle:
    """The ego car: a kinematic bicycle model driven by acceleration and steering.

    :param wheelbase: [m]; the reference point is the centre, half-way between the axles.
    :param max_speed: [m/s] speed limit; the car does not reverse.
    :param max_steer_angle: [rad] wheel angle at steering command 1.
    """

    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0
    speed: float = 0.0
    acceleration: float = 0.0  # [m/s^2] the command being applied
    steer: float = 0.0  # [-1, 1] the command being applied, positive to the right
    wheelbase: float = 2.8
    max_speed: float = 30.0
    max_steer_angle: float = 1.22

    def velocity(self, heading: float, dt: float) -> tuple[float, float, float]:
        """Advance the speed by ``dt`` and return the (vx, vy, yaw rate) to hold for that time."""
        self.speed = min(max(self.speed + self.acceleration * dt, 0.0), self.max_speed)
        # CARLA's convention: a positive steering command turns right (clockwise)
        slip = math.atan(0.5 * math.tan(-self.steer * self.max_steer_angle))
        direction = heading + slip
        yaw_rate = self.speed * math.sin(slip) / (0.5 * self.wheelbase)
        return self.speed * math.cos(direction), self.speed * math.sin(direction), yaw_rate


class Traffic:
    """Cars that follow lanes and random routes, keep their distance and take turns.

    :param network: the town.
    :param count: number of cars.
    :param mean_speed: [m/s] average desired speed; each car draws its own within +-20 %.
    """

    def __init__(self, network: RoadNetwork, count: int, mean_speed: float) -> None:
        self.network = network
        self.count = count
        self.mean_speed = mean_speed
        self.lane = np.zeros(count, dtype=np.int64)
        self.s = np.zeros(count)
        self.speed = np.zeros(count)
        self.desired_speed = np.zeros(count)
        self.next_lane = np.zeros(count, dtype=np.int64)  # the connector chosen at the lane's end
        self.reserved = np.full(count, -1, dtype=np.int64)  # connector held, -1 none
        self._lengths = np.full(count, CAR_LENGTH)
        self._rows = np.arange(count)
        self._holding = False  # whether any car holds a reservation
        self._on_road = ~network.is_connector
        self.poses = np.zeros((count, 3))

    # ------------------------------------------------------------------ episodes
    def spawn(self, rng: np.random.Generator, keep_clear: list[tuple[float, float]]) -> None:
        """Place the cars at random on road lanes, 12 m from each other and from ``keep_clear``."""
        net = self.network
        taken = [np.asarray(p, dtype=float) for p in keep_clear]
        for i in range(self.count):
            for _ in range(1000):
                lane = int(net.road_lanes[int(rng.integers(len(net.road_lanes)))])
                length = net.lanes[lane].length
                s = float(rng.uniform(3.0, max(3.5, length - 8.0)))
                x, y, _ = net.poses(np.array([lane]), np.array([s]))
                p = np.array([x[0], y[0]])
                if all(np.hypot(*(p - q)) > 12.0 for q in taken):
                    break
            taken.append(p)
            self.lane[i], self.s[i] = lane, s
            self.desired_speed[i] = self.mean_speed * rng.uniform(0.8, 1.2)
            self.speed[i] = self.desired_speed[i] * rng.uniform(0.0, 0.5)
            self.next_lane[i] = self._choose(lane, rng)
        self.reserved[:] = -1
        self._holding = False
        self._update_poses()

    def _choose(self, lane: int, rng: np.random.Generator) -> int:
        successors = self.network.lanes[lane].successors
        return successors[int(rng.integers(len(successors)))] if len(successors) > 1 else successors[0]

    def _update_poses(self) -> None:
        if self.count:
            self.poses = self.network.pose_array(self.lane, self.s)

    # ------------------------------------------------------------------ dynamics
    def step(self, dt: float, rng: np.random.Generator, obstacles: tuple[np.ndarray, ...],
             held_by_others: set[int]) -> np.ndarray:
        """Move every car by ``dt`` and return their new poses (N, 3).

        :param obstacles: (lanes, s, speeds, lengths) of other things on lanes: the ego and
            walkers on crossings.
        :param held_by_others: connectors the ego is on (traffic gives it the right of way).
        """
        if self.count == 0:
            return self.poses
        if self.count <= PLAIN_PYTHON_CARS:
            return self._step_plain(dt, rng, obstacles, held_by_others)
        net = self.network
        lane, s, speed = self.lane, self.s, self.speed
        ob_lane = np.concatenate((lane, obstacles[0]))
        ob_s = np.concatenate((s, obstacles[1]))
        lane_length = net.lane_lengths[lane]
        remaining = lane_length - s
        # distance from each car's centre to each obstacle's centre along the car's path: on the
        # same lane ahead, on a lane right after this one, or on the lane after the next connector
        same = ob_lane == lane[:, None]
        along = ob_s - s[:, None]
        in_front = same & (along > 0.0)
        ahead = np.where(in_front, along, np.inf)
        beyond = remaining[:, None] + ob_s
        next_lane = self.next_lane
        through = np.where(ob_lane == net.connector_exit[next_lane][:, None],
                           beyond + net.lane_lengths[next_lane][:, None], np.inf)
        np.minimum(ahead, np.where(net.successor_matrix[lane[:, None], ob_lane], beyond, through),
                   out=ahead)
        leader = ahead.argmin(axis=1)
        distance = ahead[self._rows, leader]
        ob_len = np.concatenate((self._lengths, obstacles[3]))
        gap = distance - 0.5 * (CAR_LENGTH + ob_len[leader])
        leader_speed = np.concatenate((speed, obstacles[2]))[leader]

        # right of way: the first car of a lane near its end asks for its connector
        if self._holding:
            self._release()
        on_road = self._on_road[lane]
        unreserved = on_road & (self.reserved < 0)
        asking = unreserved & (remaining < np.maximum(12.0, speed * speed * (0.5 / IDM_COMFORT_BRAKING) + 8.0))
        if asking.any():
            held = set(self.reserved[self.reserved >= 0].tolist()) | held_by_others
            first_in_lane = ~in_front[:, : self.count].any(axis=1)
            for i in np.flatnonzero(asking & first_in_lane).tolist():
                wanted = int(self.next_lane[i])
                if not (net.conflicts[wanted] & held):
                    self.reserved[i] = wanted
                    held.add(wanted)
                    self._holding = True
            unreserved = on_road & (self.reserved < 0)
        stop_gap = remaining - (0.5 * CAR_LENGTH + STOP_LINE)
        wait_here = unreserved & (stop_gap < gap)
        if wait_here.any():
            gap = np.where(wait_here, stop_gap, gap)
            leader_speed = np.where(wait_here, 0.0, leader_speed)

        # slow down for curves: this lane's comfortable speed, and the next's when near it
        limit = net.speed_limits[lane]
        limit = np.where(remaining < 25.0, np.minimum(limit, net.speed_limits[next_lane]), limit)
        desired = np.minimum(self.desired_speed, limit)
        acceleration = idm_acceleration(speed, desired, gap, leader_speed)
        new_speed = np.maximum(speed + acceleration * dt, 0.0)
        self.s = s + (0.5 * dt) * (speed + new_speed)
        self.speed = new_speed
        if (self.s > lane_length).any():
            self._advance_lanes(rng)
        self._update_poses()
        return self.poses

    def _step_plain(self, dt: float, rng: np.random.Generator, obstacles: tuple[np.ndarray, ...],  # noqa: C901 (a second copy of step, to be merged into it)
                    held_by_others: set[int]) -> np.ndarray:
        """:meth:`step` for a few cars, in plain Python floats: the same rules and the same
        arithmetic, operation for operation (a test checks that both give identical states),
        without the fixed cost of some fifty numpy calls on arrays of ten numbers."""
        net, n = self.network, self.count
        lengths, exits, successors, limits, on_road = net.plain_lanes
        lane, s, speed = self.lane.tolist(), self.s.tolist(), self.speed.tolist()
        next_lane = self.next_lane.tolist()
        ob_lane = lane + obstacles[0].tolist()
        ob_s = s + obstacles[1].tolist()
        ob_speed = speed + obstacles[2].tolist()
        ob_len = [CAR_LENGTH] * n + obstacles[3].tolist()
        # the obstacles by lane: a car looks only at the lanes on its path
        by_lane: dict[int, list[tuple[int, float]]] = {}
        for j, (lj, sj) in enumerate(zip(ob_lane, ob_s)):
            by_lane.setdefault(lj, []).append((j, sj))
        # the nearest thing ahead of each car along its path, as in ``step`` (ties: the lowest
        # obstacle index, as argmin's)
        remaining, gap, leader_speed, first_in_lane = [], [], [], []
        inf = math.inf
        for i in range(n):
            li, si, nl = lane[i], s[i], next_lane[i]
            rem = lengths[li] - si
            after, after_length, following = exits[nl], lengths[nl], successors[li]
            best, leader, first = inf, 0, True
            for path_lane in (li, after, *following):
                on_path = by_lane.get(path_lane)
                if on_path is None:
                    continue
                same, next_to = path_lane == li, path_lane in following
                beyond = not next_to and path_lane == after
                for j, sj in on_path:
                    d = inf
                    if same:
                        along = sj - si
                        if along > 0.0:
                            d = along
                            if j < n:
                                first = False
                    if next_to:
                        through = rem + sj
                        if through < d:
                            d = through
                    elif beyond:
                        through = rem + sj + after_length
                        if through < d:
                            d = through
                    if d < best or (d == best and j < leader):
                        best, leader = d, j
            remaining.append(rem)
            gap.append(best - 0.5 * (CAR_LENGTH + ob_len[leader]))
            leader_speed.append(ob_speed[leader])
            first_in_lane.append(first)

        # right of way: reservations are given back (as ``_release`` does), then the first car
        # of a lane near its end asks for its connector
        reserved = self.reserved.tolist()
        changed = False
        if self._holding:
            self._holding = max(reserved) >= 0
            entries, clear_s = net.plain_connector_entry, 0.5 * CAR_LENGTH + 1.0
            for i, r in enumerate(reserved):
                if r >= 0 and on_road[lane[i]] and lane[i] != entries[r] and s[i] > clear_s:
                    reserved[i] = -1
                    changed = True
        held = None
        for i in range(n):
            v = speed[i]
            if (on_road[lane[i]] and reserved[i] < 0 and first_in_lane[i]
                    and remaining[i] < max(12.0, v * v * (0.5 / IDM_COMFORT_BRAKING) + 8.0)):
                if held is None:
                    held = {r for r in reserved if r >= 0} | held_by_others
                wanted = next_lane[i]
                if not (net.conflicts[wanted] & held):
                    reserved[i] = wanted
                    held.add(wanted)
                    self._holding = True
        if changed or held is not None:
            self.reserved[:] = reserved

        # stop lines, curves, and the Intelligent Driver Model (see ``idm_acceleration``)
        stop_line = 0.5 * CAR_LENGTH + STOP_LINE
        gain = 0.5 / math.sqrt(IDM_ACCELERATION * IDM_COMFORT_BRAKING)
        desired_speed = self.desired_speed.tolist()
        wanted_gaps, ratios = [], []
        for i in range(n):
            rem, li, v = remaining[i], lane[i], speed[i]
            g, vl = gap[i], leader_speed[i]
            if on_road[li] and reserved[i] < 0 and rem - stop_line < g:
                g, vl = rem - stop_line, 0.0
            # (comparisons written out: each picks what min() / max() would, ties included)
            limit = limits[li]
            if rem < 25.0:
                next_limit = limits[next_lane[i]]
                if next_limit < limit:
                    limit = next_limit
            wanted = v * (IDM_TIME_GAP + (v - vl) * gain)
            if not wanted > 0.0:
                wanted = 0.0
            if 0.1 > g:
                g = 0.1
            wanted_gaps.append((IDM_MIN_GAP + wanted) / g)
            desired = desired_speed[i]
            if limit < desired:
                desired = limit
            if 0.1 > desired:
                desired = 0.1
            ratios.append(v / desired)
        free = (np.array(ratios) ** 4).tolist()  # numpy's power, as ``idm_acceleration``'s
        new_s, new_speed = [], []
        half_dt = 0.5 * dt
        past_end = False
        for i in range(n):
            v, w = speed[i], wanted_gaps[i]
            acceleration = IDM_ACCELERATION * (1.0 - free[i] - w * w)
            if -IDM_MAX_BRAKING > acceleration:
                acceleration = -IDM_MAX_BRAKING
            if IDM_ACCELERATION < acceleration:
                acceleration = IDM_ACCELERATION
            v1 = v + acceleration * dt
            if 0.0 > v1:
                v1 = 0.0
            new_speed.append(v1)
            s1 = s[i] + half_dt * (v + v1)
            new_s.append(s1)
            if s1 > lengths[lane[i]]:
                past_end = True
        self.s = np.array(new_s)
        self.speed = np.array(new_speed)
        if past_end:
            self._advance_lanes(rng)
        self._update_poses()
        return self.poses

    def _advance_lanes(self, rng: np.random.Generator) -> None:
        net = self.network
        for i in np.flatnonzero(self.s > net.lane_lengths[self.lane]).tolist():
            while self.s[i] > net.lane_lengths[self.lane[i]]:
                self.s[i] -= net.lane_lengths[self.lane[i]]
                if net.is_connector[self.lane[i]]:
                    self.lane[i] = net.lanes[int(self.lane[i])].successors[0]
                    self.next_lane[i] = self._choose(int(self.lane[i]), rng)
                else:
                    self.lane[i] = self.next_lane[i]
                    self.next_lane[i] = net.lanes[int(self.lane[i])].successors[0]

    def _release(self) -> None:
        """A car gives its reservation back once it is clear of the intersection."""
        net = self.network
        held = self.reserved >= 0
        self._holding = bool(held.any())
        approach = np.where(held, net.connector_entry[np.maximum(self.reserved, 0)], -2)
        clear = held & ~net.is_connector[self.lane] & (self.lane != approach)
        clear &= self.s > 0.5 * CAR_LENGTH + 1.0
        self.reserved[clear] = -1

    def corners(self) -> np.ndarray:
        """(N, 4, 2) outline corners of the cars."""
        return box_corners(self.poses[:, 0], self.poses[:, 1], self.poses[:, 2], CAR_LENGTH, CAR_WIDTH)


def idm_acceleration(speed: np.ndarray, desired: np.ndarray, gap: np.ndarray,
                     leader_speed: np.ndarray) -> np.ndarray:
    """The Intelligent Driver Model's acceleration, limited to [-IDM_MAX_BRAKING, IDM_ACCELERATION].

    An infinite ``gap`` means nothing ahead.
    """
    wanted_gap = IDM_MIN_GAP + np.maximum(
        0.0, speed * (IDM_TIME_GAP + (speed - leader_speed)
                      * (0.5 / math.sqrt(IDM_ACCELERATION * IDM_COMFORT_BRAKING))))
    interaction = (wanted_gap / np.maximum(gap, 0.1)) ** 2  # 0 where the gap is infinite
    free = (speed / np.maximum(desired, 0.1)) ** 4
    acceleration = IDM_ACCELERATION * (1.0 - free - interaction)
    return np.minimum(np.maximum(acceleration, -IDM_MAX_BRAKING), IDM_ACCELERATION)


class Walkers:
    """Pedestrians that walk over the town's crossings, wait on the far side, and walk back.

    A walker steps onto the road only when no car (nor the ego) is close to its crossing; cars
    then stop for it.

    :param network: the town.
    :param count: number of walkers.
    """

    def __init__(self, network: RoadNetwork, count: int) -> None:
        self.network = network
        self.count = count
        self.crossing = np.zeros(count, dtype=np.int64)
        self.t = np.zeros(count)  # 0 at the crossing's start, 1 at its end
        self.direction = np.ones(count)
        self.wait = np.zeros(count)
        self.xy = np.zeros((count, 2))
        self._starts = np.array([c.start for c in network.crosswalks]).reshape(-1, 2)
        self._ends = np.array([c.end for c in network.crosswalks]).reshape(-1, 2)
        self._lengths = np.hypot(*(self._ends - self._starts).T)

    def spawn(self, rng: np.random.Generator) -> None:
        """Put each walker at one end of a random crossing, waiting a few seconds."""
        if self.count == 0:
            return
        self.crossing = rng.integers(len(self.network.crosswalks), size=self.count)
        self.t = rng.integers(2, size=self.count).astype(float)
        self.direction = np.where(self.t > 0.5, -1.0, 1.0)
        self.wait = rng.uniform(0.0, 6.0, size=self.count)
        self._update_xy()

    def _update_xy(self) -> None:
        a, b = self._starts[self.crossing], self._ends[self.crossing]
        self.xy = a + self.t[:, None] * (b - a)

    def on_road(self) -> np.ndarray:
        """Which walkers are between the kerbs (half a metre of margin)."""
        half = self.network.lane_width + 0.5
        offset = np.abs(self.t - 0.5) * self._lengths[self.crossing]
        return offset < half

    def obstacles(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(lanes, s, speeds, lengths) of the walkers on the road, one entry per lane they block."""
        lanes, s = [], []
        for i in np.flatnonzero(self.on_road()).tolist():
            for lane, lane_s in self.network.crosswalks[int(self.crossing[i])].lane_s.items():
                lanes.append(lane)
                s.append(lane_s)
        n = len(lanes)
        return (np.asarray(lanes, dtype=np.int64), np.asarray(s, dtype=float), np.zeros(n),
                np.full(n, 1.0))

    def step(self, dt: float, rng: np.random.Generator, car_lanes: np.ndarray,
             car_s: np.ndarray, ego_lane: int, ego_s: float) -> np.ndarray:
        """Walk for ``dt`` seconds; returns the new positions (W, 2).

        :param car_lanes: lanes of the traffic cars; ``car_s``: their progress along them.
        :param ego_lane: the ego's lane; ``ego_s``: its progress along it.
        """
        if self.count == 0:
            return self.xy
        car_lanes, car_s = np.append(car_lanes, ego_lane), np.append(car_s, ego_s)
        waiting = self.wait > 0
        self.wait = np.maximum(self.wait - dt, 0.0)
        ready = waiting & (self.wait == 0)
        for i in np.flatnonzero(ready).tolist():
            if not self._clear(int(self.crossing[i]), car_lanes, car_s):
                self.wait[i] = 0.5  # look again in half a second
        walking = ~waiting
        self.t = np.where(walking, self.t + self.direction * WALKER_SPEED * dt / self._lengths[self.crossing],
                          self.t)
        done = walking & ((self.t >= 1.0) | (self.t <= 0.0))
        if np.any(done):
            self.t = np.clip(self.t, 0.0, 1.0)
            self.direction = np.where(done, -self.direction, self.direction)
            self.wait = np.where(done, rng.uniform(2.0, 8.0, size=self.count), self.wait)
        self._update_xy()
        return self.xy

    def _clear(self, crossing: int, car_lanes: np.ndarray, car_s: np.ndarray) -> bool:
        net = self.network
        for lane, lane_s in net.crosswalks[crossing].lane_s.items():
            distance = np.where(car_lanes == lane, lane_s - car_s, np.inf)
            feeding = net.successor_matrix[car_lanes, lane]
            distance = np.where(feeding, net.lane_lengths[car_lanes] - car_s + lane_s, distance)
            if np.any((distance > -4.0) & (distance < 30.0)):
                return False
        return True
