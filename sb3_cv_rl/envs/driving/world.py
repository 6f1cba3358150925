"""The physical world: a pymunk ``Space`` with the town's scenery, the ego car and the traffic.

pymunk does what it is good at here: bodies, the static scenery on ``space.static_body`` and
collision detection. The ego is a dynamic body whose velocity the bicycle model sets each
substep; its shape is a sensor, so pymunk reports contacts without pushing it around. Traffic
cars and walkers are kinematic bodies moved by velocity along their lanes and crossings.

The same scenery is kept as flat numpy segment arrays for the LIDAR, which intersects all its
rays with the nearby segments at once (``lidar_backend="numpy"``, the default: measured about
10x faster than one ``segment_query_first`` per ray, ``lidar_backend="pymunk"``; both agree).
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from sb3_cv_rl.envs.driving.geometry import CellGrid, cast_rays, wrap_angle
from sb3_cv_rl.envs.driving.road import RoadNetwork
from sb3_cv_rl.envs.driving.vehicles import CAR_LENGTH, CAR_WIDTH, WALKER_RADIUS, EgoVehicle

# Collision types, and ShapeFilter categories (bit masks) of the same things.
KERB, BUILDING, EGO, VEHICLE, WALKER = 1, 2, 3, 4, 5
CATEGORY = {KERB: 0b00001, BUILDING: 0b00010, EGO: 0b00100, VEHICLE: 0b01000, WALKER: 0b10000}
KIND_NAMES = {KERB: "kerb", BUILDING: "building", VEHICLE: "vehicle", WALKER: "walker"}
#: What a ray at bumper height hits: everything but the ego itself.
LOW_RAY_FILTER = pymunk.ShapeFilter(mask=pymunk.ShapeFilter.ALL_MASKS() ^ CATEGORY[EGO])
#: What a ray from the roof hits: it passes over the kerbs.
HIGH_RAY_FILTER = pymunk.ShapeFilter(mask=pymunk.ShapeFilter.ALL_MASKS() ^ CATEGORY[EGO] ^ CATEGORY[KERB])

# pymunk's Body property setters, called directly (docs/performance.md says why)
_SET_POSITION = pymunk.Body.__dict__["position"].fset
_SET_VELOCITY = pymunk.Body.__dict__["velocity"].fset
_SET_ANGLE = pymunk.Body.__dict__["angle"].fset
_SET_ANGULAR_VELOCITY = pymunk.Body.__dict__["angular_velocity"].fset

KERB_RADIUS = 0.0  # [m] kerbs are lines: the LIDAR backends then agree exactly
CELL_SIZE = 10.0  # [m] of the grid that culls scenery segments around the LIDAR
SYNC_RADIUS = 25.0  # [m] (Manhattan) cars and walkers this close to the ego are moved in the space
PARKING = (1.0e6, 1.0e6)  # [m] where the bodies of the cars and walkers far from the ego wait


class World:
    """Owns the pymunk ``Space`` of one town: scenery, ego, traffic and walker bodies.

    :param network: the town.
    :param n_vehicles: traffic cars (their bodies are made once and reused every episode).
    :param n_walkers: walkers.
    :param sync_radius: [m] cars and walkers this close to the ego (Manhattan distance) are moved
        in the space each step; the ego can touch nothing farther within a step.
    """

    def __init__(self, network: RoadNetwork, n_vehicles: int, n_walkers: int,
                 sync_radius: float = SYNC_RADIUS) -> None:
        self.network = network
        self.sync_radius = sync_radius
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.segments, kinds = network.static_segments()
        self.segment_kinds = np.where(kinds == 0, KERB, BUILDING).astype(np.int8)
        static = self.space.static_body
        scenery: list[pymunk.Shape] = []
        for x0, y0, x1, y1 in self.segments[kinds == 0].tolist():
            shape = pymunk.Segment(static, (x0, y0), (x1, y1), KERB_RADIUS)
            shape.collision_type = KERB
            shape.filter = pymunk.ShapeFilter(categories=CATEGORY[KERB])
            scenery.append(shape)
        for box in network.buildings:
            poly = pymunk.Poly(static, [tuple(p) for p in box])
            poly.collision_type = BUILDING
            poly.filter = pymunk.ShapeFilter(categories=CATEGORY[BUILDING])
            scenery.append(poly)
        self.space.add(*scenery)

        mass = 1500.0
        self.ego_body = pymunk.Body(mass, pymunk.moment_for_box(mass, (CAR_LENGTH, CAR_WIDTH)))
        self.ego_shape = pymunk.Poly.create_box(self.ego_body, (CAR_LENGTH, CAR_WIDTH))
        self.ego_shape.sensor = True  # contacts are reported, the bicycle model alone moves it
        self.ego_shape.collision_type = EGO
        self.ego_shape.filter = pymunk.ShapeFilter(categories=CATEGORY[EGO])
        self.space.add(self.ego_body, self.ego_shape)

        self.vehicle_bodies = [self._kinematic(pymunk.Poly.create_box(None, (CAR_LENGTH, CAR_WIDTH)),
                                               VEHICLE) for _ in range(n_vehicles)]
        self.walker_bodies = [self._kinematic(pymunk.Circle(None, WALKER_RADIUS), WALKER)
                              for _ in range(n_walkers)]
        self.collision: str | None = None
        for kind in (KERB, BUILDING, VEHICLE, WALKER):
            self.space.on_collision(EGO, kind, begin=self._on_ego_contact, data=KIND_NAMES[kind])
        self._grids: dict[tuple[float, bool], CellGrid] = {}  # by (max_range, kerbs)

    def _kinematic(self, shape: pymunk.Shape, kind: int) -> pymunk.Body:
        body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        shape.body = body
        shape.collision_type = kind
        shape.filter = pymunk.ShapeFilter(categories=CATEGORY[kind])
        self.space.add(body, shape)
        return body

    def _on_ego_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, kind: str) -> None:
        if self.collision is None:
            self.collision = kind

    # ------------------------------------------------------------------ moving things
    def place(self, ego_pose: tuple[float, float, float]) -> None:
        """Put the ego at (x, y, heading) and park every other body (at reset)."""
        self.ego_body.position = (ego_pose[0], ego_pose[1])
        self.ego_body.angle = ego_pose[2]
        self.ego_body.velocity = (0.0, 0.0)
        self.ego_body.angular_velocity = 0.0
        # every other body waits far away until the ego comes near it (see ``step``)
        for i, body in enumerate(self.vehicle_bodies + self.walker_bodies):
            self._park(body, i)
        self._vehicle_parked = [True] * len(self.vehicle_bodies)
        self._walker_parked = [True] * len(self.walker_bodies)
        self.collision = None

    def step(self, ego: EgoVehicle, dt: float, substeps: int, vehicle_from: np.ndarray,
             vehicle_to: np.ndarray, walker_from: np.ndarray, walker_to: np.ndarray) -> str | None:
        """Advance ``dt`` seconds in ``substeps`` pymunk steps; returns what the ego hit, if anything.

        Only the cars and walkers within ``sync_radius`` of the ego, the only ones it could
        touch during the step, are in the space's town: each is put at its pose and given the
        velocity that brings it to its next pose in ``dt``. The others wait far away.

        :param ego: the :class:`~sb3_cv_rl.envs.driving.vehicles.EgoVehicle`, integrated here.
        :param vehicle_from: (N, 3) traffic poses now; ``vehicle_to``: after ``dt``.
        :param walker_from: (W, 2) walker positions now; ``walker_to``: after ``dt``.
        """
        self.collision = None
        ex, ey = ego.x, ego.y
        if len(vehicle_from):
            self._sync(self.vehicle_bodies, self._vehicle_parked, vehicle_from, vehicle_to, dt, ex, ey)
        if len(walker_from):
            self._sync(self.walker_bodies, self._walker_parked, walker_from, walker_to, dt, ex, ey)
        h = dt / substeps
        body = self.ego_body
        angle = body.angle
        space_step = self.space.step
        for _ in range(substeps):
            vx, vy, w = ego.velocity(angle, h)
            _SET_VELOCITY(body, (vx, vy))
            _SET_ANGULAR_VELOCITY(body, w)
            space_step(h)
            angle = body.angle
        x, y = body.position
        ego.x, ego.y, ego.heading = x, y, float(wrap_angle(angle))
        return self.collision

    def _sync(self, bodies: list[pymunk.Body], parked: list[bool], pose_from: np.ndarray,
              pose_to: np.ndarray, dt: float, ex: float, ey: float) -> None:
        """Put the bodies near the ego at their poses, moving towards the next ones; park the
        others far outside the town, where they cannot touch anything."""
        radius, turning = self.sync_radius, pose_from.shape[1] == 3
        for i, (p, q) in enumerate(zip(pose_from.tolist(), pose_to.tolist())):  # a few: plain Python
            body = bodies[i]
            x, y = p[0], p[1]
            if abs(x - ex) + abs(y - ey) < radius:
                _SET_POSITION(body, (x, y))
                _SET_VELOCITY(body, ((q[0] - x) / dt, (q[1] - y) / dt))
                if turning:
                    h, h1 = p[2], q[2]
                    _SET_ANGLE(body, h)
                    _SET_ANGULAR_VELOCITY(body, wrap_angle(h1 - h) / dt)
                parked[i] = False
            elif not parked[i]:
                self._park(body, i)
                parked[i] = True

    @staticmethod
    def _park(body: pymunk.Body, index: int) -> None:
        body.position = (PARKING[0] + 20.0 * index, PARKING[1])
        body.velocity = (0.0, 0.0)
        body.angular_velocity = 0.0

    # ------------------------------------------------------------------ LIDAR
    def nearby_segments(self, x: float, y: float, max_range: float, kerbs: bool = True) -> np.ndarray:
        """(S, 4) scenery segments (buildings, and kerbs if ``kerbs``) that can be within
        ``max_range`` of (x, y)."""
        grid = self._grids.get((max_range, kerbs))
        if grid is None:
            segments = self.segments if kerbs else self.segments[self.segment_kinds == BUILDING]
            grid = self._grids[max_range, kerbs] = CellGrid(self.network.bounds, CELL_SIZE, segments,
                                                            max_range + 1e-6)
        return grid.at(x, y)

    def cast_rays(self, origin: tuple[float, float], first_angle: float, n_rays: int, max_range: float,
                  agent_segments: np.ndarray, kerbs: bool = True, backend: str = "numpy") -> np.ndarray:
        """Distance along each of ``n_rays`` rays (world angles ``first_angle + k * 2 pi / n_rays``)
        to the first building, car or walker (and kerb, if ``kerbs``), or ``max_range``.

        :param agent_segments: (A, 4) outline segments of the other cars and walkers.
        :param kerbs: whether kerbs stop the rays (a scanner at bumper height) or not (one on
            the roof, which sees over them).
        :param backend: ``numpy`` (vectorised) or ``pymunk`` (``segment_query_first`` per ray).
        """
        if backend == "pymunk":
            angles = first_angle + np.arange(n_rays) * (2 * math.pi / n_rays)
            return self._cast_rays_pymunk(origin, angles, max_range,
                                          LOW_RAY_FILTER if kerbs else HIGH_RAY_FILTER)
        segments = self.nearby_segments(origin[0], origin[1], max_range, kerbs)
        if len(agent_segments):
            segments = np.concatenate([segments, agent_segments])
        return cast_rays(origin, first_angle, n_rays, max_range, segments)

    def _cast_rays_pymunk(self, origin: tuple[float, float], angles: np.ndarray,
                          max_range: float, shape_filter: pymunk.ShapeFilter) -> np.ndarray:
        ox, oy = origin
        out = np.full(len(angles), max_range)
        query = self.space.segment_query_first
        for k, a in enumerate(angles.tolist()):
            hit = query((ox, oy), (ox + max_range * math.cos(a), oy + max_range * math.sin(a)),
                        0.0, shape_filter)
            if hit is not None:
                out[k] = hit.alpha * max_range
        return out
