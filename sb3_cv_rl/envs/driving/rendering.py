"""Drawing the driving world with OpenCV: the static map raster, ego-aligned windows, the dashcam's
perspective projection, and the render panel.

The static town is rasterised once per town and resolution (roads, lane lines, kerbs,
sidewalks, building footprints). Each step a sensor takes its view of it with a single
``cv2.warpAffine`` (top-down windows) or ``cv2.warpPerspective`` (the dashcam's ground plane),
then draws the moving things on top.
"""

from __future__ import annotations

import math
import os

import cv2
import numpy as np

from sb3_cv_rl.envs.driving.road import SIDEWALK_WIDTH, RoadNetwork

SHIFT = 3  # sub-pixel bits of cv2 polygon coordinates
SCALE = 1 << SHIFT

# colours (RGB)
BIRDEYE_ROAD = (96, 96, 96)
BIRDEYE_LINE = (220, 220, 220)
BIRDEYE_KERB = (160, 160, 160)
BIRDEYE_BUILDING = (48, 44, 56)
BIRDEYE_ROUTE = (0, 0, 255)
BIRDEYE_VEHICLE = (0, 255, 0)
BIRDEYE_WALKER = (255, 160, 0)
BIRDEYE_EGO = (255, 0, 0)
GROUND_GRASS = (78, 110, 60)
GROUND_SIDEWALK = (150, 150, 146)
GROUND_ROAD = (66, 66, 70)
GROUND_KERB = (205, 205, 200)
GROUND_CENTRE_LINE = (235, 205, 70)
GROUND_BUILDING = (105, 98, 92)
SKY_TOP, SKY_HORIZON = (92, 150, 215), (200, 220, 235)
VEHICLE_COLOURS = ((200, 40, 40), (40, 90, 200), (230, 230, 230), (40, 40, 40), (220, 170, 30),
                   (120, 120, 130), (30, 140, 80), (150, 60, 160))
WALKER_COLOUR = (230, 120, 40)
BUILDING_COLOUR = (168, 150, 132)


class MapRaster:
    """The static town drawn top-down at ``metres_per_pixel``: a semantic map for the bird-eye
    view, a textured ground for the dashcam and the drivable-area mask for the LIDAR.

    :param network: the town.
    :param metres_per_pixel: resolution (the LIDAR's ``lidar_bin``).
    """

    def __init__(self, network: RoadNetwork, metres_per_pixel: float) -> None:
        self.mpp = metres_per_pixel
        x0, y0, x1, y1 = network.bounds
        self.x0, self.y1 = x0, y1
        self.width = int(math.ceil((x1 - x0) / metres_per_pixel))
        self.height = int(math.ceil((y1 - y0) / metres_per_pixel))
        shape = (self.height, self.width)
        roads = [self.pixels(p) for p in network.road_polygons()]
        kerbs = [self.pixels(k) for k in network.kerbs]
        buildings = [self.pixels(b) for b in network.buildings]
        line = max(1, int(round(0.15 / metres_per_pixel)))
        dashes = [self.pixels(d) for c in network.centre_lines for d in _dashes(c, 3.0, 3.0)]

        self.drivable = np.zeros(shape, np.uint8)
        cv2.fillPoly(self.drivable, roads, 255, cv2.LINE_8, SHIFT)

        self.birdeye = np.zeros(shape + (3,), np.uint8)
        cv2.fillPoly(self.birdeye, roads, BIRDEYE_ROAD, cv2.LINE_8, SHIFT)
        cv2.fillPoly(self.birdeye, buildings, BIRDEYE_BUILDING, cv2.LINE_8, SHIFT)
        cv2.polylines(self.birdeye, kerbs, False, BIRDEYE_KERB, line, cv2.LINE_8, SHIFT)
        cv2.polylines(self.birdeye, dashes, False, BIRDEYE_LINE, line, cv2.LINE_8, SHIFT)

        self.ground = np.empty(shape + (3,), np.uint8)
        self.ground[:] = GROUND_GRASS
        size = 2 * int(round(SIDEWALK_WIDTH / metres_per_pixel)) + 1
        sidewalk = cv2.dilate(self.drivable, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)))
        self.ground[sidewalk > 0] = GROUND_SIDEWALK
        self.ground[self.drivable > 0] = GROUND_ROAD
        cv2.fillPoly(self.ground, buildings, GROUND_BUILDING, cv2.LINE_8, SHIFT)
        cv2.polylines(self.ground, kerbs, False, GROUND_KERB, line + 1, cv2.LINE_AA, SHIFT)
        cv2.polylines(self.ground, dashes, False, GROUND_CENTRE_LINE, line + 1, cv2.LINE_AA, SHIFT)
        for crossing in network.crosswalks:  # zebra stripes
            a, b = crossing.start, crossing.end
            across = (b - a) / np.hypot(*(b - a))
            along = np.array([-across[1], across[0]])
            for k in np.arange(1.0, np.hypot(*(b - a)) - 1.0, 1.0):
                p = a + across * k
                stripe = np.stack([p - along * 1.5, p + along * 1.5, p + along * 1.5 + across * 0.5,
                                   p - along * 1.5 + across * 0.5])
                cv2.fillPoly(self.ground, [self.pixels(stripe)], (225, 225, 225), cv2.LINE_8, SHIFT)

    def pixels(self, points: np.ndarray) -> np.ndarray:
        """World points (K, 2) as fixed-point raster coordinates for cv2 drawing with ``SHIFT``."""
        col = (points[:, 0] - self.x0) / self.mpp - 0.5
        row = (self.y1 - points[:, 1]) / self.mpp - 0.5
        return np.round(np.stack([col, row], axis=1) * SCALE).astype(np.int32)

    def raster_from_world(self) -> np.ndarray:
        """3x3 matrix taking world (x, y, 1) to raster (col, row, 1)."""
        return np.array([[1 / self.mpp, 0.0, -self.x0 / self.mpp - 0.5],
                         [0.0, -1 / self.mpp, self.y1 / self.mpp - 0.5],
                         [0.0, 0.0, 1.0]])


def map_raster(network: RoadNetwork, metres_per_pixel: float) -> MapRaster:
    """The network's raster at this resolution, drawn once and kept on the network."""
    cache = network.__dict__.setdefault("_rasters", {})
    if metres_per_pixel not in cache:
        cache[metres_per_pixel] = MapRaster(network, metres_per_pixel)
    return cache[metres_per_pixel]


def _dashes(line: np.ndarray, dash: float, gap: float) -> list[np.ndarray]:
    a, b = line
    length = float(np.hypot(*(b - a)))
    u = (b - a) / length
    return [np.stack([a + u * t, a + u * min(t + dash, length)])
            for t in np.arange(gap / 2, length, dash + gap)]


class EgoWindow:
    """The square top-down view around the ego: ``obs_range`` metres, ``d_behind`` of them behind
    the car, forward pointing up, ``size`` pixels a side.

    :param x, y, heading: the ego's pose.
    """

    def __init__(self, x: float, y: float, heading: float, obs_range: float, d_behind: float,
                 size: int) -> None:
        self.x, self.y = x, y
        self.mpp = obs_range / size
        self.size = size
        self.ahead = obs_range - d_behind
        self.half = obs_range / 2
        self.forward = (math.cos(heading), math.sin(heading))
        self.right = (math.sin(heading), -math.cos(heading))

    def to_pixels(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 2) as float window pixel coordinates (col, row)."""
        dx, dy = points[..., 0] - self.x, points[..., 1] - self.y
        col = (dx * self.right[0] + dy * self.right[1] + self.half) / self.mpp - 0.5
        row = (self.ahead - dx * self.forward[0] - dy * self.forward[1]) / self.mpp - 0.5
        return np.stack([col, row], axis=-1)

    def fixed(self, points: np.ndarray) -> np.ndarray:
        """World points as fixed-point pixel coordinates for cv2 drawing with ``SHIFT``."""
        return np.round(self.to_pixels(points) * SCALE).astype(np.int32)

    def from_raster(self, raster: MapRaster, image: np.ndarray, interpolation: int) -> np.ndarray:
        """This window cut out of a raster-aligned ``image`` with one ``cv2.warpAffine``."""
        k = self.mpp / raster.mpp
        (fx, fy), (rx, ry) = self.forward, self.right
        a, b, m = self.ahead / self.mpp, self.half / self.mpp, raster.mpp
        col0 = (self.x - raster.x0) / m - 0.5 + k * (fx * (a - 0.5) + rx * (0.5 - b))
        row0 = (raster.y1 - self.y) / m - 0.5 - k * (fy * (a - 0.5) + ry * (0.5 - b))
        matrix = np.array([[k * rx, -k * fx, col0], [-k * ry, k * fy, row0]])
        return cv2.warpAffine(image, matrix, (self.size, self.size),
                              flags=interpolation | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0)


class Dashcam:
    """A forward pinhole camera on the ego's roof: ground-plane homography plus extruded boxes.

    :param width, height: image size in pixels.
    :param fov: [deg] horizontal field of view.
    :param mount_height: [m] above the ground; ``mount_forward``: [m] ahead of the car's centre.
    :param far: [m] the distance beyond which the ground is haze.
    """

    def __init__(self, width: int, height: int, fov: float, mount_height: float = 1.7,
                 mount_forward: float = 0.8, far: float = 80.0) -> None:
        self.width, self.height = width, height
        self.focal = (width / 2) / math.tan(math.radians(fov) / 2)
        self.cx, self.cy = width / 2, height / 2
        self.mount_height, self.mount_forward, self.far = mount_height, mount_forward, far
        self.near = 0.3
        self.sky_rows = min(height, int(math.ceil(self.cy - 0.5 + self.focal * mount_height / far)))
        t = np.linspace(0.0, 1.0, height)[:, None, None]
        self.sky = np.broadcast_to(
            (np.array(SKY_TOP) * (1 - t) + np.array(SKY_HORIZON) * t).astype(np.uint8),
            (height, width, 3)).copy()
        h = mount_height
        self._column_slopes = (np.arange(width) + 0.5 - self.cx) / self.focal
        self._rows = np.arange(height, dtype=np.float64)
        self._ground_from_pixel = np.array([[h, 0.0, h * (0.5 - self.cx)],
                                            [0.0, 0.0, self.focal * h],
                                            [0.0, 1.0, 0.5 - self.cy]])

    def pose(self, x: float, y: float, heading: float) -> tuple[float, float, float, float, float, float]:
        """Camera position (x, y), forward (fx, fy) and right (rx, ry) vectors for an ego pose."""
        fx, fy = math.cos(heading), math.sin(heading)
        return x + fx * self.mount_forward, y + fy * self.mount_forward, fx, fy, fy, -fx

    def render(self, raster: MapRaster, ego: tuple[float, float, float], walls: "Walls",
               corners: np.ndarray, heights: np.ndarray, colours: list[tuple[int, int, int]]
               ) -> np.ndarray:
        """The camera image (H, W, 3) uint8.

        :param walls: the buildings' walls.
        :param corners: (K, 4, 2) footprints of the moving things with height (cars, walkers).
        :param heights: (K,) their heights [m]; ``colours``: their RGB colours.
        """
        cx, cy, fx, fy, rx, ry = pose = self.pose(*ego)
        world_from_ground = np.array([[rx, fx, cx], [ry, fy, cy], [0.0, 0.0, 1.0]])
        matrix = raster.raster_from_world() @ world_from_ground @ self._ground_from_pixel
        image = cv2.warpPerspective(raster.ground, matrix, (self.width, self.height),
                                    flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                    borderMode=cv2.BORDER_CONSTANT, borderValue=GROUND_GRASS)
        image[: self.sky_rows] = self.sky[: self.sky_rows]
        wall_depth, wall_mask = self._draw_walls(image, pose, walls)
        if len(corners):
            self._draw_boxes(image, pose, corners, heights, colours, wall_depth, wall_mask)
        return image

    def _draw_walls(self, image: np.ndarray, pose: tuple[float, ...], walls: "Walls"
                    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Cast one ray per image column against the walls facing the camera and fill each
        column's wall span; returns the wall depth of each column (inf: none) and the wall mask."""
        cx, cy, fx, fy, rx, ry = pose
        ends = walls.ends - (cx, cy)  # (S, 2, 2)
        depth = ends[..., 0] * fx + ends[..., 1] * fy
        side = ends[..., 0] * rx + ends[..., 1] * ry
        mid_x, mid_y = walls.mid[:, 0] - cx, walls.mid[:, 1] - cy
        keep = (walls.normal[:, 0] * mid_x + walls.normal[:, 1] * mid_y < 0)  # facing the camera
        keep &= (depth.max(axis=1) > self.near) & (depth.min(axis=1) < self.far)
        slope = self.width / 2 / self.focal
        keep &= ~((side[:, 0] > slope * depth[:, 0]) & (side[:, 1] > slope * depth[:, 1]))
        keep &= ~((side[:, 0] < -slope * depth[:, 0]) & (side[:, 1] < -slope * depth[:, 1]))
        index = np.flatnonzero(keep)
        if len(index) == 0:
            return np.full(self.width, np.inf), None
        z0, z1 = depth[index, 0], depth[index, 1]
        x0, x1 = side[index, 0], side[index, 1]
        a = self._column_slopes[:, None]
        dz, dx = z1 - z0, x1 - x0
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (a * z0 - x0) / (dx - a * dz)
        z = z0 + t * dz
        z[~((t >= 0.0) & (t <= 1.0) & (z > self.near))] = np.inf
        nearest = z.argmin(axis=1)
        columns = np.arange(self.width)
        wall_depth = z[columns, nearest]
        hit = np.isfinite(wall_depth)
        if not hit.any():
            return wall_depth, None
        which = index[nearest]
        f, h0 = self.focal, self.mount_height
        safe = np.where(hit, wall_depth, 1.0)
        top = self.cy - 0.5 + f * (h0 - walls.height[which]) / safe
        bottom = self.cy - 0.5 + f * h0 / safe
        rows = self._rows[:, None]
        mask = (rows >= top) & (rows <= bottom) & hit
        colour = walls.colour[which]
        corner = np.zeros(self.width, bool)
        corner[1:] = which[1:] != which[:-1]  # darken the columns where one wall meets another
        colour = np.where(corner[:, None], colour * 0.7, colour).astype(np.uint8)
        image[mask] = np.broadcast_to(colour, image.shape)[mask]
        self._wall_colour = colour
        return wall_depth, mask

    def _draw_boxes(self, image: np.ndarray, pose: tuple[float, ...], corners: np.ndarray,
                    heights: np.ndarray, colours: list[tuple[int, int, int]],
                    wall_depth: np.ndarray, wall_mask: np.ndarray | None) -> None:
        cx, cy, fx, fy, rx, ry = pose
        dx, dy = corners[..., 0] - cx, corners[..., 1] - cy
        depth = dx * fx + dy * fy
        side = dx * rx + dy * ry
        limit = (self.width / 2 / self.focal) * np.maximum(depth, self.near)
        visible = (depth.max(axis=1) > self.near) & (depth.min(axis=1) < self.far)
        visible &= ~np.all(side > limit + 0.5, axis=1) & ~np.all(side < -limit - 0.5, axis=1)
        order = np.flatnonzero(visible)
        if len(order) == 0:
            return
        order = order[np.argsort(-np.hypot(dx[order], dy[order]).min(axis=1))]  # far to near
        z = np.maximum(depth[order], self.near)
        u = self.cx + self.focal * side[order] / z - 0.5
        f, h0 = self.focal, self.mount_height
        v_bottom = self.cy + f * h0 / z - 0.5
        v_top = self.cy + f * (h0 - heights[order, None]) / z - 0.5
        bottom = np.round(np.stack([u, v_bottom], axis=2) * SCALE).astype(np.int32)
        top = np.round(np.stack([u, v_top], axis=2) * SCALE).astype(np.int32)
        fp = corners[order]
        edge = np.roll(fp, -1, axis=1) - fp
        area = np.sum(fp[..., 0] * np.roll(fp[..., 1], -1, axis=1)
                      - np.roll(fp[..., 0], -1, axis=1) * fp[..., 1], axis=1)
        orientation = np.where(area > 0, 1.0, -1.0)[:, None]  # counter-clockwise footprints: +1
        nx, ny = orientation * edge[..., 1], -orientation * edge[..., 0]  # outward normals
        mid = fp + 0.5 * edge
        facing = (cx - mid[..., 0]) * nx + (cy - mid[..., 1]) * ny > 0
        behind = (depth[order] <= self.near) & (np.roll(depth[order], -1, axis=1) <= self.near)
        facing &= ~behind
        shade = 0.55 + 0.45 * np.abs(nx * rx + ny * ry) / np.maximum(np.hypot(nx, ny), 1e-9)
        span = np.clip(np.stack([np.floor(u.min(axis=1)), np.ceil(u.max(axis=1))], axis=1),
                       0, self.width - 1).astype(np.int64)
        nearest = z.min(axis=1)
        for row, k in enumerate(order.tolist()):
            c0, c1 = span[row]
            in_front = wall_depth[c0:c1 + 1] < nearest[row]
            if in_front.all():
                continue  # hidden behind a building
            colour = colours[k]
            for i in np.flatnonzero(facing[row]).tolist():
                j = (i + 1) % 4
                face = np.stack([bottom[row, i], bottom[row, j], top[row, j], top[row, i]])
                cv2.fillPoly(image, [face], tuple(int(c * shade[row, i]) for c in colour),
                             cv2.LINE_8, SHIFT)
            if heights[k] < h0:
                cv2.fillPoly(image, [top[row]], tuple(min(255, int(c * 1.15) + 10) for c in colour),
                             cv2.LINE_8, SHIFT)
            if in_front.any() and wall_mask is not None:  # partly hidden: put the walls back
                self._wall_layer_fix(image, wall_mask, wall_depth, nearest[row], c0, c1)

    def _wall_layer_fix(self, image: np.ndarray, wall_mask: np.ndarray, wall_depth: np.ndarray,
                        depth: float, c0: int, c1: int) -> None:
        columns = np.zeros(self.width, bool)
        columns[c0:c1 + 1] = wall_depth[c0:c1 + 1] < depth
        mask = wall_mask & columns[None, :]
        image[mask] = np.broadcast_to(self._wall_colour, image.shape)[mask]


class Walls:
    """The buildings' walls as segments with outward normals, heights and colours.

    :param network: the town; its buildings are boxes with counter-clockwise corners.
    """

    def __init__(self, network: RoadNetwork) -> None:
        boxes = np.array(network.buildings).reshape(-1, 4, 2)
        self.ends = np.stack([boxes, np.roll(boxes, -1, axis=1)], axis=2).reshape(-1, 2, 2)
        edge = self.ends[:, 1] - self.ends[:, 0]
        area = np.sum(boxes[..., 0] * np.roll(boxes[..., 1], -1, axis=1)
                      - np.roll(boxes[..., 0], -1, axis=1) * boxes[..., 1], axis=1)
        sign = np.repeat(np.where(area > 0, 1.0, -1.0), 4)
        length = np.maximum(np.hypot(edge[:, 0], edge[:, 1]), 1e-9)
        self.normal = np.stack([sign * edge[:, 1], -sign * edge[:, 0]], axis=1) / length[:, None]
        self.mid = self.ends.mean(axis=1)
        self.height = np.repeat(network.building_heights(), 4)
        shade = 0.62 + 0.38 * np.abs(self.normal[:, 1])  # north and south faces lighter
        self.colour = np.array(BUILDING_COLOUR)[None, :] * shade[:, None]


def walls_of(network: RoadNetwork) -> Walls:
    """The network's :class:`Walls`, made once and kept on the network."""
    if "_walls" not in network.__dict__:
        network.__dict__["_walls"] = Walls(network)
    return network.__dict__["_walls"]


def panel(views: list[np.ndarray], size: int) -> np.ndarray:
    """Views side by side, each resized to ``size`` x ``size`` (gym-carla's window layout)."""
    tiles = [cv2.resize(v, (size, size), interpolation=cv2.INTER_NEAREST) for v in views]
    return np.concatenate(tiles, axis=1)


class Window:
    """The ``human`` render mode's window, opened on the first frame."""

    def __init__(self, title: str) -> None:
        if os.name != "nt" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise RuntimeError(
                "render_mode='human' needs a display (no DISPLAY or WAYLAND_DISPLAY is set); "
                "use render_mode='rgb_array' and save the frames instead"
            )
        self.title = title

    def show(self, frame: np.ndarray, fps: float) -> None:
        """Show an RGB frame and wait a frame's time."""
        try:
            cv2.imshow(self.title, cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
            cv2.waitKey(max(1, int(1000 / fps)))
        except cv2.error as error:
            raise RuntimeError(
                "render_mode='human' needs an OpenCV build with GUI support "
                "(opencv-python, not opencv-python-headless); use render_mode='rgb_array' instead"
            ) from error

    def close(self) -> None:
        """Close the window."""
        try:
            cv2.destroyWindow(self.title)
        except cv2.error:
            pass
