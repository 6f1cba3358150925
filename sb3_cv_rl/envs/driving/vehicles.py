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
WALKER_SPEED = 1.4  # [m/s]


@dataclass
class Ahead:
    """What each car of :class:`Traffic` has ahead on its path this step (lists, one per car)."""

    remaining: list[float]  # [m] to the end of its lane
    gap: list[float]  # [m] bumper to bumper to the leader (inf: nothing ahead), or to the stop line
    leader_speed: list[float]  # [m/s] of the leader (0 for a stop line)
    first_in_lane: list[bool]  # no other car ahead on its lane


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
        self._holding = False  # whether any car holds a reservation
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
        """Move every car by ``dt`` and return their new poses (N, 3), in four phases: each car
        finds what is ahead on its path (:meth:`_leaders`), the cars near an intersection take
        turns (:meth:`_right_of_way`), the IDM gives each car its acceleration, and the cars move.

        :param obstacles: (lanes, s, speeds, lengths) of other things on lanes: the ego and
            walkers on crossings.
        :param held_by_others: connectors the ego is on (traffic gives it the right of way).
        """
        if self.count == 0:
            return self.poses
        # a few cars each: plain Python floats, without the fixed cost of numpy calls on arrays
        # of ten numbers
        lanes, s, speeds = self.lane.tolist(), self.s.tolist(), self.speed.tolist()
        next_lanes = self.next_lane.tolist()
        ahead = self._leaders(lanes, s, speeds, next_lanes, obstacles)
        self._right_of_way(lanes, s, speeds, next_lanes, ahead, held_by_others)
        desired = self._desired_speeds(lanes, next_lanes, ahead.remaining)
        acceleration = idm_acceleration(speeds, desired, ahead.gap, ahead.leader_speed)
        self._move(dt, lanes, s, speeds, acceleration, rng)
        return self.poses

    def _leaders(self, lanes: list[int], s: list[float], speeds: list[float], next_lanes: list[int],
                 obstacles: tuple[np.ndarray, ...]) -> Ahead:
        """For each car the nearest thing ahead on its path, centre to centre: another car or an
        obstacle on its lane ahead of it, on a lane right after its lane, or on the lane after
        its next connector. Ties go to the lowest index (cars, then obstacles)."""
        n = self.count
        net = self.network
        lengths, exits, successors = net.lane_length_list, net.connector_exits, net.successor_sets
        ob_speeds = speeds + obstacles[2].tolist()
        ob_lengths = [CAR_LENGTH] * n + obstacles[3].tolist()
        by_lane: dict[int, list[tuple[int, float]]] = {}  # a car looks only at the lanes on its path
        for j, (lane_j, s_j) in enumerate(zip(lanes + obstacles[0].tolist(), s + obstacles[1].tolist(),
                                              strict=True)):
            by_lane.setdefault(lane_j, []).append((j, s_j))
        remaining, gaps, leader_speeds, first_in_lane = [], [], [], []
        for i in range(n):
            lane, s_i = lanes[i], s[i]
            to_end = lengths[lane] - s_i
            following = successors[lane]
            best, leader, first = math.inf, 0, True
            for j, s_j in by_lane.get(lane, ()):  # on its lane, ahead of it
                along = s_j - s_i
                if along > 0.0:
                    first = first and j >= n
                    if along < best or (along == best and j < leader):
                        best, leader = along, j
            for path_lane in following:  # on the lanes right after its lane
                for j, s_j in by_lane.get(path_lane, ()):
                    distance = to_end + s_j
                    if distance < best or (distance == best and j < leader):
                        best, leader = distance, j
            after = exits[next_lanes[i]]  # the lane its next connector leads to
            if after not in following:
                connector_length = lengths[next_lanes[i]]
                for j, s_j in by_lane.get(after, ()):
                    distance = to_end + s_j + connector_length
                    if distance < best or (distance == best and j < leader):
                        best, leader = distance, j
            remaining.append(to_end)
            gaps.append(best - 0.5 * (CAR_LENGTH + ob_lengths[leader]))
            leader_speeds.append(ob_speeds[leader])
            first_in_lane.append(first)
        return Ahead(remaining, gaps, leader_speeds, first_in_lane)

    def _right_of_way(self, lanes: list[int], s: list[float], speeds: list[float], next_lanes: list[int],
                      ahead: Ahead, held_by_others: set[int]) -> None:
        """Reservations: a car clear of its intersection gives its connector back; the first car
        of a lane near its end asks for its next connector, granted when no conflicting one is
        held (by a car or the ego). A car without one stops at the stop line: ``ahead``'s gap and
        leader speed become the stop line's."""
        net, reserved = self.network, self.reserved.tolist()
        on_road = net.is_road_lane
        changed = False
        if self._holding:
            self._holding = max(reserved) >= 0
            entries, clear_s = net.connector_entries, 0.5 * CAR_LENGTH + 1.0
            for i, held in enumerate(reserved):
                if held >= 0 and on_road[lanes[i]] and lanes[i] != entries[held] and s[i] > clear_s:
                    reserved[i] = -1
                    changed = True
        taken: set[int] | None = None
        for i in range(self.count):
            if on_road[lanes[i]] and reserved[i] < 0 and ahead.first_in_lane[i]:
                if ahead.remaining[i] < reservation_distance(speeds[i]):
                    if taken is None:
                        taken = {held for held in reserved if held >= 0} | held_by_others
                    wanted = next_lanes[i]
                    if not (net.conflicts[wanted] & taken):
                        reserved[i] = wanted
                        taken.add(wanted)
                        self._holding = True
        if changed or taken is not None:
            self.reserved[:] = reserved
        stop_line = 0.5 * CAR_LENGTH + STOP_LINE
        for i in range(self.count):
            to_stop_line = ahead.remaining[i] - stop_line
            if on_road[lanes[i]] and reserved[i] < 0 and to_stop_line < ahead.gap[i]:
                ahead.gap[i], ahead.leader_speed[i] = to_stop_line, 0.0

    def _desired_speeds(self, lanes: list[int], next_lanes: list[int], remaining: list[float]) -> list[float]:
        """Each car's desired speed, slowed for curves: this lane's comfortable speed, and the
        next lane's within 25 m of it."""
        limits = self.network.speed_limits
        desired = []
        for lane, next_lane, to_end, own in zip(lanes, next_lanes, remaining, self.desired_speed.tolist(),
                                                strict=True):
            limit = min(limits[lane], limits[next_lane]) if to_end < 25.0 else limits[lane]
            desired.append(min(own, limit))
        return desired

    def _move(self, dt: float, lanes: list[int], s: list[float], speeds: list[float], acceleration: list[float],
              rng: np.random.Generator) -> None:
        """Constant acceleration over ``dt`` (speeds stop at 0), then onto the next lanes."""
        lengths, half_dt = self.network.lane_length_list, 0.5 * dt
        new_s, new_speed, past_end = [], [], False
        for lane, s_i, v, a in zip(lanes, s, speeds, acceleration, strict=True):
            v_next = max(v + a * dt, 0.0)
            s_next = s_i + half_dt * (v + v_next)
            new_s.append(s_next)
            new_speed.append(v_next)
            past_end = past_end or s_next > lengths[lane]
        self.s, self.speed = np.array(new_s), np.array(new_speed)
        if past_end:
            self._advance_lanes(rng)
        self._update_poses()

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

    def corners(self) -> np.ndarray:
        """(N, 4, 2) outline corners of the cars."""
        return box_corners(self.poses[:, 0], self.poses[:, 1], self.poses[:, 2], CAR_LENGTH, CAR_WIDTH)


def reservation_distance(speed: float) -> float:
    """How far before the end of its lane [m] a car at ``speed`` [m/s] asks for its next
    connector: in time to stop comfortably at the stop line, and 12 m before it at least."""
    return max(12.0, speed * speed * (0.5 / IDM_COMFORT_BRAKING) + 8.0)


def idm_acceleration(speeds: list[float], desired: list[float], gaps: list[float],
                     leader_speeds: list[float]) -> list[float]:
    """The Intelligent Driver Model's acceleration of each car, limited to
    [-IDM_MAX_BRAKING, IDM_ACCELERATION]: ``a (1 - (v / v0)^4 - (s* / gap)^2)`` with the wanted
    gap ``s* = s0 + max(0, v T + v (v - v_leader) / (2 sqrt(a b)))``. An infinite gap means
    nothing ahead.
    """
    gain = 0.5 / math.sqrt(IDM_ACCELERATION * IDM_COMFORT_BRAKING)
    # (v / v0)^4 with numpy's power, whose last bit can differ from Python's
    free = (np.array([v / max(v0, 0.1) for v, v0 in zip(speeds, desired, strict=True)]) ** 4).tolist()
    accelerations = []
    for v, gap, v_leader, free_term in zip(speeds, gaps, leader_speeds, free, strict=True):
        wanted_gap = IDM_MIN_GAP + max(0.0, v * (IDM_TIME_GAP + (v - v_leader) * gain))
        ratio = wanted_gap / max(gap, 0.1)  # 0 where the gap is infinite
        acceleration = IDM_ACCELERATION * (1.0 - free_term - ratio * ratio)
        accelerations.append(min(max(acceleration, -IDM_MAX_BRAKING), IDM_ACCELERATION))
    return accelerations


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
