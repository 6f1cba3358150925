"""The ego's sensors, one class each with ``space()`` and ``observe(scene)``, chosen by
``DrivingConfig.observations``: ``camera``, ``lidar``, ``birdeye``, ``lidar_scan``, ``state``,
``route``.

A :class:`Scene` holds what the sensors look at for one step and computes the shared parts
(the ego-aligned window, the other cars' outlines) only when a sensor first asks for them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
from gymnasium import spaces

from sb3_cv_rl.envs.driving.config import DrivingConfig
from sb3_cv_rl.envs.driving.geometry import box_corners
from sb3_cv_rl.envs.driving.rendering import (
    BIRDEYE_EGO,
    BIRDEYE_ROUTE,
    BIRDEYE_VEHICLE,
    BIRDEYE_WALKER,
    SCALE,
    SHIFT,
    VEHICLE_COLOURS,
    WALKER_COLOUR,
    Dashcam,
    EgoWindow,
    MapRaster,
    Walls,
)
from sb3_cv_rl.envs.driving.route import Route
from sb3_cv_rl.envs.driving.vehicles import CAR_LENGTH, CAR_WIDTH, WALKER_RADIUS
from sb3_cv_rl.envs.driving.world import World

_EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])  # a box's edges, corner to next corner

VEHICLE_HEIGHT = 1.5  # [m]
HIT_DOT = 0.3  # [m] across: the size of a LIDAR hit point in the LIDAR image
WALKER_HEIGHT = 1.8  # [m]


class Scene:
    """Everything the sensors may look at after one step.

    :param vehicle_history: (N, 4, 2) outlines of the traffic cars, oldest first, newest last.
    :param walker_xy: (W, 2) walker positions.
    :param route: the ego's route; ``progress``: how far along it the ego is [m].
    :param state: (4,) lateral distance, -delta_yaw, speed, vehicle_front (unclipped).
    """

    def __init__(self, config: DrivingConfig, world: World, raster: MapRaster,
                 ego: tuple[float, float, float], vehicle_history: Sequence[np.ndarray],
                 walker_xy: np.ndarray, route: Route, progress: float, state: np.ndarray,
                 walls: Walls) -> None:
        self.config = config
        self.world = world
        self.raster = raster
        self.ego = ego
        self.vehicle_history = vehicle_history
        self.walker_xy = walker_xy
        self.route = route
        self.progress = progress
        self.state = state
        self.walls = walls
        # the lazily computed parts, made on the first use
        self._waypoints: np.ndarray | None = None
        self._window: EgoWindow | None = None
        self._walker_corners: np.ndarray | None = None
        self._agent_segments: np.ndarray | None = None

    @property
    def waypoints(self) -> np.ndarray:
        """(max_waypt, 3) route waypoints ahead (x, y, heading)."""
        if self._waypoints is None:
            c = self.config
            self._waypoints = self.route.waypoints(self.progress, c.max_waypt, c.waypoint_spacing)
        return self._waypoints

    @property
    def vehicle_corners(self) -> np.ndarray:
        """(N, 4, 2) outlines of the traffic cars now."""
        return self.vehicle_history[-1]

    @property
    def window(self) -> EgoWindow:
        """The ego-aligned square of the LIDAR and bird-eye images."""
        if self._window is None:
            c = self.config
            self._window = EgoWindow(*self.ego, c.obs_range, c.d_behind, c.obs_size)
        return self._window

    @property
    def walker_corners(self) -> np.ndarray:
        """(W, 4, 2) walkers as small squares (what the LIDAR and dashcam see of them)."""
        if self._walker_corners is None:
            n = len(self.walker_xy)
            if n == 0:
                self._walker_corners = np.zeros((0, 4, 2))
            else:
                self._walker_corners = box_corners(self.walker_xy[:, 0], self.walker_xy[:, 1], np.zeros(n),
                                                   2 * WALKER_RADIUS, 2 * WALKER_RADIUS)
        return self._walker_corners

    @property
    def agent_segments(self) -> np.ndarray:
        """(A, 4) outline segments of the cars and walkers within 60 m (Manhattan)."""
        if self._agent_segments is None:
            self._agent_segments = self._outline_segments()
        return self._agent_segments

    def _outline_segments(self) -> np.ndarray:
        corners = self.vehicle_corners
        if len(self.walker_xy):
            corners = np.concatenate([corners, self.walker_corners])
        if len(corners) == 0:
            return np.zeros((0, 4))
        ex, ey = self.ego[0], self.ego[1]
        near = [i for i, (x, y) in enumerate(corners[:, 0].tolist()) if abs(x - ex) + abs(y - ey) < 60.0]
        # (x, y) of each corner and of the next
        return corners.take(near, axis=0).take(_EDGES, axis=1).reshape(-1, 4)

    def route_pixels(self) -> np.ndarray:
        """The route from the ego through the waypoints, as fixed-point window coordinates."""
        return self.window.fixed_from_ego(self.waypoints[:, :2])


def state_bounds(out_lane_thres: float) -> tuple[np.ndarray, np.ndarray]:
    """gym-carla's bounds of the state vector: [-out_lane_thres, -1, -5, 0] .. [out_lane_thres, 1, 30, 1]."""
    return (np.array([-out_lane_thres, -1.0, -5.0, 0.0], np.float32),
            np.array([out_lane_thres, 1.0, 30.0, 1.0], np.float32))


def hit_dot(metres_per_pixel: float) -> np.ndarray | None:
    """The kernel that draws a LIDAR hit about ``HIT_DOT`` across; None: one pixel is enough."""
    dot = int(round(HIT_DOT / metres_per_pixel))
    return np.ones((dot, dot), np.uint8) if dot > 1 else None


def mark_hits(image: np.ndarray, fixed: np.ndarray, dot: np.ndarray | None) -> None:
    """Set channel 0 of the square ``image`` to 255 at the LIDAR hits ``fixed`` (K, 2), fixed-point
    (col, row) pixel coordinates; those outside the image are left out."""
    size = image.shape[0]
    cr = (fixed * (1.0 / SCALE)).round().astype(np.int64)
    inside = np.all((cr >= 0) & (cr < size), axis=1)  # column and row both in the image
    cr = cr.take(inside.nonzero()[0], axis=0)
    if dot is None:
        image[cr[:, 1], cr[:, 0], 0] = 255
    else:
        points = np.zeros((size, size), np.uint8)
        points[cr[:, 1], cr[:, 0]] = 255
        dots: np.ndarray = cv2.dilate(points, dot)
        image[:, :, 0] |= dots


class Sensor:
    """One observation key: its space, and how to read it from a :class:`Scene`."""

    name = ""

    def __init__(self, config: DrivingConfig) -> None:
        self.config = config

    def space(self) -> spaces.Box:
        """The Box this sensor's readings lie in."""
        raise NotImplementedError

    def observe(self, scene: Scene) -> np.ndarray:
        """The reading for this step."""
        raise NotImplementedError


class ImageSensor(Sensor):
    """A square RGB uint8 image of ``obs_size`` pixels."""

    def space(self) -> spaces.Box:
        size = self.config.obs_size
        return spaces.Box(0, 255, (size, size, 3), np.uint8)


class CameraSensor(ImageSensor):
    """Forward dashcam: road, lane markings, kerbs, and cars, walkers and buildings with height,
    in perspective (``camera_fov`` degrees, mounted 1.7 m up, 0.8 m ahead of the centre)."""

    name = "camera"

    def __init__(self, config: DrivingConfig) -> None:
        super().__init__(config)
        self.dashcam = Dashcam(config.obs_size, config.obs_size, config.camera_fov)
        n = config.number_of_vehicles
        self._vehicle_heights = np.full(n, VEHICLE_HEIGHT)
        self._colours = np.array([VEHICLE_COLOURS[i % len(VEHICLE_COLOURS)] for i in range(n)],
                                 dtype=np.float64).reshape(-1, 3)

    def observe(self, scene: Scene) -> np.ndarray:
        n_v, n_w = len(scene.vehicle_corners), len(scene.walker_xy)
        if n_w:
            corners = np.concatenate([scene.vehicle_corners, scene.walker_corners])
            heights = np.concatenate([self._vehicle_heights[:n_v], np.full(n_w, WALKER_HEIGHT)])
            colours = np.concatenate([self._colours[:n_v], np.tile(WALKER_COLOUR, (n_w, 1))])
        else:
            corners, heights, colours = scene.vehicle_corners, self._vehicle_heights[:n_v], self._colours[:n_v]
        return self.dashcam.render(scene.raster, scene.ego, scene.walls, corners, heights, colours)


class LidarSensor(ImageSensor):
    """gym-carla's LIDAR image over the ego window: channel 0 (red) the points where rays hit
    cars, walkers, kerbs or buildings; channel 1 (green) the drivable ground the rays reach;
    channel 2 (blue) the route waypoints.

    The LIDAR sits on the roof, as gym-carla's: its ``lidar_rays`` rays pass over the kerbs (which
    show wherever the rays reach them) and stop at buildings, cars and walkers.
    """

    name = "lidar"

    def __init__(self, config: DrivingConfig) -> None:
        super().__init__(config)
        ahead = config.obs_range - config.d_behind
        self.max_range = math.hypot(max(ahead, config.d_behind), config.obs_range / 2)
        self.n_rays = config.lidar_rays
        self.route_width = max(1, int(round(1.0 / config.metres_per_pixel)))
        angles = np.arange(self.n_rays) * (2 * math.pi / self.n_rays)  # from the car's heading
        # ray k's end per metre, in fixed-point window pixels (col, row): forward is up (-row),
        # the car's right is +col; the rays turn with the car, so these are fixed. Flat: the col
        # and row of each ray in turn
        mpp = config.metres_per_pixel
        self._steps = (np.stack([-np.sin(angles) / mpp, -np.cos(angles) / mpp], axis=1) * SCALE).ravel()
        self._every_8th = np.arange(self.n_rays) % 8 == 0
        # the ego's place in the window, in fixed-point pixels: the same in every window
        window = EgoWindow(0.0, 0.0, 0.0, config.obs_range, config.d_behind, config.obs_size)
        self._centre = np.tile([window.ego_col * SCALE, window.ego_row * SCALE], self.n_rays)
        self._dot = hit_dot(mpp)

    def observe(self, scene: Scene) -> np.ndarray:
        size = self.config.obs_size
        x, y, heading = scene.ego
        distance = scene.world.cast_rays((x, y), heading, self.n_rays, self.max_range,
                                         scene.agent_segments, kerbs=False,
                                         backend=self.config.lidar_backend)
        window = scene.window
        flat_ends = distance.repeat(2)
        flat_ends *= self._steps
        flat_ends += self._centre
        ends = flat_ends.reshape(-1, 2)  # (N, 2) fixed-point (col, row) where each ray ends
        hit = distance < self.max_range
        # the region the rays reach; away from hits, every 8th ray is enough for its outline
        outline = hit | self._every_8th
        outline[1:] |= hit[:-1]
        outline[:-1] |= hit[1:]
        seen = np.zeros((size, size), np.uint8)
        cv2.fillPoly(seen, [ends.take(outline.nonzero()[0], axis=0).round().astype(np.int32)], 255,
                     cv2.LINE_8, SHIFT)
        # kerbs (channel 0) and drivable ground (1) where the rays reach (kerbs are low: the
        # rays pass over them); the raster's channel 2 is empty, the route is drawn there first
        lidar = window.from_raster(scene.raster, scene.raster.lidar_channels, cv2.INTER_NEAREST)
        image: np.ndarray
        if self.config.display_route:
            image = np.zeros((size, size, 3), np.uint8)
            cv2.polylines(image, [scene.route_pixels()], False, (0, 0, 255), self.route_width,
                          cv2.LINE_8, SHIFT)
            cv2.bitwise_or(lidar, image, dst=image, mask=seen)  # outside ``seen`` the route alone
        else:
            image = cv2.bitwise_and(lidar, lidar, mask=seen)
        mark_hits(image, ends.take(hit.nonzero()[0], axis=0), self._dot)
        return image


class BirdeyeSensor(ImageSensor):
    """The semantic top-down view of the ego window: roads, lane lines, kerbs, buildings, the
    route (blue), traffic (green, ``max_past_step`` steps of it), walkers (orange), the ego (red)."""

    name = "birdeye"

    def observe(self, scene: Scene) -> np.ndarray:
        window = scene.window
        image = window.from_raster(scene.raster, scene.raster.birdeye, cv2.INTER_NEAREST)
        if self.config.display_route:
            cv2.polylines(image, [scene.route_pixels()], False, BIRDEYE_ROUTE,
                          max(1, int(round(1.0 / self.config.metres_per_pixel))), cv2.LINE_8, SHIFT)
        history = scene.vehicle_history
        for age, corners in enumerate(history):
            if len(corners):
                shade = (age + 1) / len(history)
                colour = tuple(int(c * shade) for c in BIRDEYE_VEHICLE)
                cv2.fillPoly(image, list(window.fixed(corners)), colour, cv2.LINE_8, SHIFT)
        if len(scene.walker_xy):
            cv2.fillPoly(image, list(window.fixed(scene.walker_corners)), BIRDEYE_WALKER,
                         cv2.LINE_8, SHIFT)
        x, y, heading = scene.ego
        ego = box_corners(np.array([x]), np.array([y]), np.array([heading]), CAR_LENGTH, CAR_WIDTH)
        cv2.fillPoly(image, list(window.fixed(ego)), BIRDEYE_EGO, cv2.LINE_8, SHIFT)
        return image


class LidarScanSensor(Sensor):
    """Raw LIDAR beams as a vector: ``lidar_scan_beams`` distances, normalised by
    ``lidar_scan_range``; beam 0 points straight ahead, the others follow counter-clockwise.

    A planar scanner at bumper height: kerbs stop its beams, as do buildings, cars and walkers.
    """

    name = "lidar_scan"

    def space(self) -> spaces.Box:
        return spaces.Box(0.0, 1.0, (self.config.lidar_scan_beams,), np.float32)

    def observe(self, scene: Scene) -> np.ndarray:
        c = self.config
        x, y, heading = scene.ego
        distance = scene.world.cast_rays((x, y), heading, c.lidar_scan_beams, c.lidar_scan_range,
                                         scene.agent_segments, kerbs=True, backend=c.lidar_backend)
        return (distance / c.lidar_scan_range).astype(np.float32)


class StateSensor(Sensor):
    """gym-carla's state vector [lateral_distance, -delta_yaw, speed, vehicle_front], clipped to
    its bounds [-out_lane_thres, -1, -5, 0] .. [out_lane_thres, 1, 30, 1]."""

    name = "state"

    def __init__(self, config: DrivingConfig) -> None:
        super().__init__(config)
        self.low, self.high = state_bounds(config.out_lane_thres)

    def space(self) -> spaces.Box:
        return spaces.Box(self.low, self.high, dtype=np.float32)

    def observe(self, scene: Scene) -> np.ndarray:
        return np.minimum(np.maximum(scene.state, self.low), self.high, dtype=np.float32)


ROUTE_RANGE = 50.0  # [m] how far ahead the route sensor looks for the next connector lane


class RouteSensor(Sensor):
    """What a navigation map tells of the route's next connector lane (an intersection's lane or
    a corner), ``[distance, turn, crossing]``: the distance along the route to it /
    ``ROUTE_RANGE`` (50 m), clipped to [0, 1] (0 while the ego is on it, 1 when none lies
    within 50 m); its heading change / pi, positive for a left turn (0 when none); 1 when
    other connectors cross or merge into it (an intersection, not a corner). The map alone
    decides it: no other car enters it."""

    name = "route"

    def space(self) -> spaces.Box:
        return spaces.Box(np.array([0.0, -1.0, 0.0], np.float32), np.ones(3, np.float32), dtype=np.float32)

    def observe(self, scene: Scene) -> np.ndarray:
        route, progress = scene.route, scene.progress
        index = route.next_connector(progress)
        if index is None or route.lane_offsets[index] - progress >= ROUTE_RANGE:
            return np.array([1.0, 0.0, 0.0], np.float32)
        network = route.network
        lane = network.lanes[route.lanes[index]]
        return np.array([max(route.lane_offsets[index] - progress, 0.0) / ROUTE_RANGE, lane.turn / math.pi,
                         1.0 if network.conflicts[lane.index] else 0.0], np.float32)


SENSORS: dict[str, type[Sensor]] = {
    cls.name: cls for cls in (CameraSensor, LidarSensor, BirdeyeSensor, LidarScanSensor, StateSensor, RouteSensor)
}
