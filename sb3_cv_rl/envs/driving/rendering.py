"""Drawing the driving world with OpenCV: the static map raster, ego-aligned windows, the dashcam's
perspective projection, and the render panel.

The static town is rasterised once per town and resolution (roads, lane lines, kerbs,
sidewalks, building footprints). Each step a sensor takes its view of it with a single
``cv2.warpAffine`` (top-down windows) or ``cv2.warpPerspective`` (the dashcam's ground plane),
then draws the moving things on top.
"""

from __future__ import annotations

import functools
import math
import os

import cv2
import numpy as np

from sb3_cv_rl.envs.driving.geometry import CellGrid
from sb3_cv_rl.envs.driving.road import SIDEWALK_WIDTH, RoadNetwork

SHIFT = 3  # sub-pixel bits of cv2 polygon coordinates
TOWN_CACHE_SIZE = 8  # towns whose raster and walls are kept (random towns: one per reset)

# The columns of a face row (``Walls.table``, ``_box_faces``): its ground segment x0 y0 x1 y1, its
# outward normal, normal . a point on it, its height, its box id, its colour, and a constant 1.
FACE_NORMAL, FACE_OFFSET, FACE_HEIGHT, FACE_BOX, FACE_COLOUR, FACE_ONE = slice(4, 6), 6, 7, 8, slice(9, 12), 12
FACE_COLUMNS = 13
# The columns of ``faces @ Dashcam._cull`` (see ``Dashcam._draw_faces``): the eight tests at each
# end, both ends' offsets to the right and depths, and the numerators of the quad's corners.
CULL_TESTS_END0, CULL_TESTS_END1, CULL_OFFSETS, CULL_DEPTHS, CULL_NUMERATORS = (
    slice(0, 8), slice(8, 16), slice(16, 18), slice(18, 20), slice(20, 28))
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
    view, a textured ground for the dashcam, and the LIDAR's channels (kerbs, drivable ground).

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

        drivable = np.zeros(shape, np.uint8)
        for road in roads:  # one call each: cv2 fills overlapping polygons of one call even-odd
            cv2.fillPoly(drivable, [road], 255, cv2.LINE_8, SHIFT)
        kerb_mask = np.zeros(shape, np.uint8)
        cv2.polylines(kerb_mask, kerbs, False, 255, max(1, int(round(0.25 / metres_per_pixel))),
                      cv2.LINE_8, SHIFT)

        # what the LIDAR image starts from: kerbs 255 in channel 0, drivable ground 255 in
        # channel 1, channel 2 empty (the route goes there)
        self.lidar_channels = np.zeros(shape + (3,), np.uint8)
        self.lidar_channels[..., 0] = np.where(kerb_mask > 0, 255, 0)
        self.lidar_channels[..., 1] = np.where(drivable > 0, 255, 0)

        self.birdeye = np.zeros(shape + (3,), np.uint8)
        self.birdeye[drivable > 0] = BIRDEYE_ROAD
        cv2.fillPoly(self.birdeye, buildings, BIRDEYE_BUILDING, cv2.LINE_8, SHIFT)
        cv2.polylines(self.birdeye, kerbs, False, BIRDEYE_KERB, line, cv2.LINE_8, SHIFT)
        cv2.polylines(self.birdeye, dashes, False, BIRDEYE_LINE, line, cv2.LINE_8, SHIFT)

        self.ground = np.empty(shape + (3,), np.uint8)
        self.ground[:] = GROUND_GRASS
        size = 2 * int(round(SIDEWALK_WIDTH / metres_per_pixel)) + 1
        sidewalk = cv2.dilate(drivable, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)))
        self.ground[sidewalk > 0] = GROUND_SIDEWALK
        self.ground[drivable > 0] = GROUND_ROAD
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


@functools.lru_cache(maxsize=TOWN_CACHE_SIZE)
def map_raster(network: RoadNetwork, metres_per_pixel: float) -> MapRaster:
    """The town's raster at this resolution: drawn once per town and resolution (the few most
    recent are kept, so the envs of one process that share a fixed town share its raster)."""
    return MapRaster(network, metres_per_pixel)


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
        self.ego_col = self.half / self.mpp - 0.5  # where the ego's centre is
        self.ego_row = self.ahead / self.mpp - 0.5
        # world (x, y) -> (col, row): col grows to the car's right, row backwards; plain floats
        # here, the arrays only when a sensor asks for them
        (fx, fy), (rx, ry) = self.forward, self.right
        k = 1.0 / self.mpp
        m00, m01, m10, m11 = rx * k, -fx * k, ry * k, -fy * k
        self._affine = (m00, m01, m10, m11, self.ego_col - (x * m00 + y * m10),
                        self.ego_row - (x * m01 + y * m11))
        self._fixed: np.ndarray | None = None

    @property
    def _fixed_affine(self) -> np.ndarray:
        """(3, 2): rows 0-1 the matrix, row 2 the offset, of :meth:`fixed` (the pixel affine
        times SCALE, a power of two: exact)."""
        if self._fixed is None:
            m00, m01, m10, m11, c0, c1 = self._affine
            self._fixed = np.array(((m00 * SCALE, m01 * SCALE), (m10 * SCALE, m11 * SCALE),
                                    (c0 * SCALE, c1 * SCALE)))
        return self._fixed

    def fixed(self, points: np.ndarray) -> np.ndarray:
        """World points as fixed-point pixel coordinates for cv2 drawing with ``SHIFT``."""
        affine = self._fixed_affine
        return (points @ affine[:2] + affine[2]).round().astype(np.int32)

    def fixed_from_ego(self, points: np.ndarray) -> np.ndarray:
        """(K + 1, 2) int32: the ego's centre (the same in every window), then world points
        (K, 2), as fixed-point pixel coordinates for cv2 drawing with ``SHIFT``."""
        affine = self._fixed_affine
        pixels = np.empty((len(points) + 1, 2), np.int32)
        pixels[0] = round(self.ego_col * SCALE), round(self.ego_row * SCALE)
        np.rint(points @ affine[:2] + affine[2], out=pixels[1:], casting="unsafe")
        return pixels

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
        self.near = 0.3  # [m] depth of the near clipping plane
        self.mover_reach = 60.0  # [m] (Manhattan) cars and walkers farther away are not drawn
        self.sky_rows = min(height, int(math.ceil(self.cy - 0.5 + self.focal * mount_height / far)))
        t = np.linspace(0.0, 1.0, height)[:, None, None]
        self.sky = np.broadcast_to(
            (np.array(SKY_TOP) * (1 - t) + np.array(SKY_HORIZON) * t).astype(np.uint8),
            (height, width, 3)).copy()
        h = mount_height
        self._below_haze = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, self.sky_rows], [0.0, 0.0, 1.0]])
        self._ground_from_pixel = np.array([[h, 0.0, h * (0.5 - self.cx)],
                                            [0.0, 0.0, self.focal * h],
                                            [0.0, 1.0, 0.5 - self.cy]])
        self._ground_below_haze = self._ground_from_pixel @ self._below_haze
        # its entries that are not 0 or 1, for ``render`` to multiply out in plain floats (see there)
        g = self._ground_below_haze
        self._ground_terms = (float(g[0, 0]), float(g[0, 2]), float(g[1, 2]), float(g[2, 2]))
        self._slope = width / 2 / self.focal + 0.05  # of the field of view's sides, with a margin
        # the face culling matrix (see ``_draw_faces``): its rows are the FACE_ columns, its
        # columns the CULL_ ones; the entries that depend on the pose are rewritten each frame.
        # Each end has eight tests (the last three always pass: a constant 1); the numerators
        # are the face's quad corners in fixed point (each to be divided by its end's depth):
        # bottom of end 0 (u, v), bottom of end 1, top of end 1, top of end 0.
        self._cull = np.zeros((FACE_COLUMNS, CULL_NUMERATORS.stop))
        end_rows = [(0, 1, FACE_ONE), (2, 3, FACE_ONE)]  # an end's x, y and the constant 1
        facing_rows = (FACE_NORMAL.start, FACE_NORMAL.start + 1, FACE_OFFSET)
        entries = [(row, column) for end, tests in enumerate((CULL_TESTS_END0, CULL_TESTS_END1))
                   for column, rows in zip(range(tests.start, tests.start + 5), [end_rows[end]] * 4 + [facing_rows])
                   for row in rows]
        entries += [(row, first + end) for first in (CULL_OFFSETS.start, CULL_DEPTHS.start) for end in (0, 1)
                    for row in end_rows[end]]
        entries += [(row, column) for column, end in zip(range(CULL_NUMERATORS.start, CULL_NUMERATORS.stop),
                                                         _QUAD_ENDS.repeat(2)) for row in end_rows[end]]
        self._cull_entries = np.ravel_multi_index(np.array(entries).T, self._cull.shape)
        always = [column for tests in (CULL_TESTS_END0, CULL_TESTS_END1)
                  for column in range(tests.stop - 3, tests.stop)]
        self._cull[FACE_ONE, always] = 1.0
        top_v = [CULL_NUMERATORS.start + 5, CULL_NUMERATORS.start + 7]
        self._cull[FACE_HEIGHT, top_v] = -SCALE * self.focal  # a top's v: (mount height - height) f / z

    def pose(self, x: float, y: float, heading: float) -> tuple[float, float, float, float, float, float]:
        """Camera position (x, y), forward (fx, fy) and right (rx, ry) vectors for an ego pose."""
        fx, fy = math.cos(heading), math.sin(heading)
        return x + fx * self.mount_forward, y + fy * self.mount_forward, fx, fy, fy, -fx

    def render(self, raster: MapRaster, ego: tuple[float, float, float], walls: Walls,
               corners: np.ndarray, heights: np.ndarray, colours: np.ndarray) -> np.ndarray:
        """The camera image (H, W, 3) uint8.

        :param walls: the buildings' walls.
        :param corners: (K, 4, 2) footprints of the moving things with height (cars, walkers),
            corners clockwise as :func:`~sb3_cv_rl.envs.driving.world.box_corners` gives them.
        :param heights: (K,) their heights [m]; ``colours``: (K, 3) their RGB colours.
        """
        cx, cy, fx, fy, rx, ry = pose = self.pose(*ego)
        image = self.sky.copy()
        rows = self.height - self.sky_rows  # only the ground nearer than ``far`` is warped
        if rows > 0:
            # raster <- world <- ground <- pixel, all multiplied out by hand: the raster from
            # ground matrix is [[a, b, c], [d, e, f], [0, 0, 1]], the ground below haze one
            # [[h, 0, p], [0, 0, q], [0, 1, r]] (one numpy call fewer than a matrix product)
            k, m = 1.0 / raster.mpp, raster.mpp
            a, b, c = k * rx, k * fx, (cx - raster.x0) / m - 0.5
            d, e, f = -k * ry, -k * fy, (raster.y1 - cy) / m - 0.5
            h, p, q, r = self._ground_terms
            matrix = np.array(((a * h, c, a * p + b * q + c * r), (d * h, f, d * p + e * q + f * r),
                               (0.0, 1.0, r)))
            cv2.warpPerspective(raster.ground, matrix,
                                (self.width, rows), dst=image[self.sky_rows:],
                                flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                borderMode=cv2.BORDER_CONSTANT, borderValue=GROUND_GRASS)
        faces = walls.near(cx, cy)
        movers = None
        if len(corners):
            near = []  # the movers ahead and within reach (a few: plain Python)
            for i, (px, py) in enumerate(corners[:, 0].tolist()):
                dx, dy = px - cx, py - cy
                if dx * fx + dy * fy > -6.0 and abs(dx) + abs(dy) < self.mover_reach:
                    near.append(i)
            if near:
                movers = (corners, heights, colours)
                faces = np.concatenate([faces, _box_faces(corners.take(near, axis=0), heights.take(near),
                                                          colours.take(near, axis=0), np.array(near))])
        if len(faces):
            self._draw_faces(image, pose, faces, movers)
        return image

    def _draw_faces(self, image: np.ndarray, pose: tuple[float, ...], faces: np.ndarray,
                    movers: tuple[np.ndarray, np.ndarray, np.ndarray] | None) -> None:
        """Extrude ground segments into vertical faces and paint the ones facing the camera
        far to near, box by box. ``faces`` has the layout of :attr:`Walls.table`; box ids are
        building indices, or -1 - index for movers."""
        cx, cy, fx, fy, rx, ry = pose
        # One matrix product gives per face the ten numbers of the culling test, each to be
        # positive (both ends' depth beyond the near plane and short of ``far``, inside the
        # field of view's sides; the camera outside the face), and both ends' offsets x and
        # depths z; a face is kept when each of the five tests holds at one end at least.
        s, zc, xc, near, far = self._slope, cx * fx + cy * fy, cx * rx + cy * ry, self.near, self.far
        sfr, sfl, sgr, sgl = s * fx - rx, s * fy - ry, s * fx + rx, s * fy + ry
        self._cull.flat[self._cull_entries] = (
            # end 0: depth - near, far - depth, inside the right side, the left side; facing
            fx, fy, -zc - near, -fx, -fy, zc + far, sfr, sfl, xc - s * zc, sgr, sgl, -xc - s * zc,
            cx, cy, -1.0,
            # end 1
            fx, fy, -zc - near, -fx, -fy, zc + far, sfr, sfl, xc - s * zc, sgr, sgl, -xc - s * zc,
            cx, cy, -1.0,
            # offsets to the right, and depths, of both ends
            rx, ry, -xc, rx, ry, -xc, fx, fy, -zc, fx, fy, -zc,
            # the quad's numerators: u = S (f x + uc z) / z, v = S ((mount height - height) f
            # + vc z) / z, with the height's term in the matrix already (its entry is constant)
            *self._numerators(fx, fy, rx, ry, xc, zc))
        culled = faces @ self._cull
        tests = culled > 0.0
        passed = tests[:, CULL_TESTS_END0] | tests[:, CULL_TESTS_END1]  # (F, 8): each test passed at one end
        keep = np.flatnonzero(passed.all(axis=1))
        if len(keep) == 0:
            return
        culled, faces = culled.take(keep, axis=0), faces.take(keep, axis=0)
        x, z = culled[:, CULL_OFFSETS], culled[:, CULL_DEPTHS]  # (K, 2) offset to the right, depth: both ends
        # quad corners: bottom of end 0, bottom of end 1, top of end 1, top of end 0, in fixed
        # point (pixels times SCALE)
        if np.logical_or.reduce(z < near, axis=None):  # clip to the near plane, then project
            z0, z1, x0, x1 = z[:, 0], z[:, 1], x[:, 0], x[:, 1]
            with np.errstate(divide="ignore", invalid="ignore"):
                t0 = np.where(z0 < near, (near - z0) / (z1 - z0), 0.0)
                t1 = np.where(z1 < near, (near - z1) / (z0 - z1), 0.0)
            z = np.stack([z0 + t0 * (z1 - z0), z1 + t1 * (z0 - z1)], axis=1)
            x = np.stack([x0 + t0 * (x1 - x0), x1 + t1 * (x0 - x1)], axis=1)
            w = ((self.focal * SCALE) / z).take(_QUAD_ENDS, axis=1)
            quads = np.empty((len(z), 4, 2))
            np.multiply(x.take(_QUAD_ENDS, axis=1), w, out=quads[:, :, 0])
            quads[:, :, 0] += (self.cx - 0.5) * SCALE
            quads[:, :, 1] = (self.mount_height - faces[:, FACE_HEIGHT, None] * _QUAD_TOP) * w + (self.cy - 0.5) * SCALE
        else:  # the numerators from the matrix product, over their ends' depths
            quads = (culled[:, CULL_NUMERATORS] / culled.take(_QUAD_DEPTHS, axis=1)).reshape(-1, 4, 2)
        # faces seen edge-on (less than half a pixel wide) cover no pixel
        wide = (np.abs(quads[:, 1, 0] - quads[:, 0, 0]) > 0.5 * SCALE).nonzero()[0]
        if len(wide) == 0:
            return
        np.minimum(np.maximum(quads, -4096.0 * SCALE, out=quads), 4096.0 * SCALE, out=quads)
        quads = np.rint(quads, out=quads).astype(np.int32)
        distance = z * z + x * x
        distance = np.minimum(distance[:, 0], distance[:, 1])
        if len(wide) < len(z):
            quads, distance = quads.take(wide, axis=0), distance.take(wide)
            faces = faces.take(wide, axis=0)
        boxes = faces[:, FACE_BOX].astype(np.int64).tolist()
        colours = faces[:, FACE_COLOUR].astype(np.uint8).tolist()
        # far boxes first (by their nearest face), each box's faces together, in table order
        nearest: dict[int, float] = {}
        for box, box_distance in zip(boxes, distance.tolist(), strict=True):
            if box not in nearest or box_distance < nearest[box]:
                nearest[box] = box_distance
        keys = [(-nearest[box], box) for box in boxes]
        order = sorted(range(len(boxes)), key=keys.__getitem__)
        last = len(order) - 1
        for position, face in enumerate(order):
            cv2.fillConvexPoly(image, quads[face], colours[face], cv2.LINE_8, SHIFT)
            box = boxes[face]
            if box < 0 and movers is not None and (position == last or boxes[order[position + 1]] != box):
                mover = -1 - box  # a mover: its top after its sides
                corners, heights, colours_in = movers
                top = tuple(min(255, int(c * 1.15) + 10) for c in colours_in[mover].tolist())
                self._draw_top(image, pose, corners[mover].tolist(), float(heights[mover]), top)

    def _numerators(self, fx: float, fy: float, rx: float, ry: float, xc: float, zc: float
                    ) -> tuple[float, ...]:
        """The pose's entries of the culling matrix's columns 20-27 (rows: the end's x, y, 1)."""
        f, uc, vc = self.focal * SCALE, (self.cx - 0.5) * SCALE, (self.cy - 0.5) * SCALE
        u = (f * rx + uc * fx, f * ry + uc * fy, -f * xc - uc * zc)
        v = (vc * fx, vc * fy, self.mount_height * f - vc * zc)
        return u + v + u + v + u + v + u + v

    def _draw_top(self, image: np.ndarray, pose: tuple[float, ...], footprint: list[list[float]],
                  height: float, colour: tuple[int, ...]) -> None:
        """The top of a box lower than the camera, if it lies in front of it (plain floats:
        four points are cheaper without numpy)."""
        if height >= self.mount_height:
            return
        cx, cy, fx, fy, rx, ry = pose
        f, u_c, v_c = self.focal, self.cx - 0.5, self.cy - 0.5
        up = f * (self.mount_height - height)
        points = []
        for px, py in footprint:
            dx, dy = px - cx, py - cy
            z = dx * fx + dy * fy
            if z <= self.near:
                return
            points.append((round((u_c + f * (dx * rx + dy * ry) / z) * SCALE),
                           round((v_c + up / z) * SCALE)))
        cv2.fillConvexPoly(image, np.array(points, np.int32), colour, cv2.LINE_8, SHIFT)


_MOVER_SHADE = np.array([1.0, 0.75, 0.9, 0.75])  # front, right side, back, left side
_QUAD_ENDS = np.array([0, 1, 1, 0])  # which end of a face each corner of its quad is at
_QUAD_TOP = np.array([0.0, 0.0, 1.0, 1.0])  # which corners are at the face's top
_QUAD_DEPTHS = CULL_DEPTHS.start + _QUAD_ENDS.repeat(2)  # the culled column of each quad number's depth


def _box_faces(corners: np.ndarray, heights: np.ndarray, colours: np.ndarray, ids: np.ndarray
               ) -> np.ndarray:
    """Faces of clockwise boxes (K, 4, 2) as rows of :attr:`Walls.table` (box ids -1 - ids)."""
    out = np.empty((len(corners), 4, FACE_COLUMNS))
    out[:, :, 0:2] = corners
    following = out[:, :, 2:4]
    following[...] = corners.take(_NEXT_INDEX, axis=1)
    edge = following - corners
    edge_x, edge_y = edge[:, :, 0], edge[:, :, 1]
    length = np.maximum(np.hypot(edge_x, edge_y), 1e-9)
    normal_x, normal_y = FACE_NORMAL.start, FACE_NORMAL.start + 1
    out[:, :, normal_x], out[:, :, normal_y] = -edge_y / length, edge_x / length  # clockwise: outward is left
    out[:, :, FACE_OFFSET] = out[:, :, normal_x] * corners[:, :, 0] + out[:, :, normal_y] * corners[:, :, 1]
    out[:, :, FACE_HEIGHT] = heights[:, None]
    out[:, :, FACE_BOX] = (-1 - ids)[:, None]
    out[:, :, FACE_COLOUR] = colours[:, None, :] * _MOVER_SHADE[None, :, None]
    out[:, :, FACE_ONE] = 1.0
    return out.reshape(-1, FACE_COLUMNS)


_NEXT = [1, 2, 3, 0]  # the next corner of a box
_NEXT_INDEX = np.array(_NEXT)


class Walls:
    """The buildings' walls as segments with outward normals, heights and colours, and a grid
    that finds the ones a camera at some place can see within ``reach`` metres.

    :param network: the town.
    :param reach: [m] walls farther than this from the camera are not drawn.
    """

    CELL = 20.0  # [m]

    def __init__(self, network: RoadNetwork, reach: float = 50.0) -> None:
        boxes = np.array(network.buildings).reshape(-1, 4, 2)
        ends = np.stack([boxes, boxes[:, _NEXT]], axis=2).reshape(-1, 2, 2)
        self.ends = ends.reshape(-1, 4)
        edge = ends[:, 1] - ends[:, 0]
        area = np.sum(boxes[..., 0] * boxes[:, _NEXT, 1] - boxes[:, _NEXT, 0] * boxes[..., 1], axis=1)
        sign = np.repeat(np.where(area > 0, 1.0, -1.0), 4)
        length = np.maximum(np.hypot(edge[:, 0], edge[:, 1]), 1e-9)
        self.normal = np.stack([sign * edge[:, 1], -sign * edge[:, 0]], axis=1) / length[:, None]
        self.height = np.repeat(network.building_heights(), 4)
        shade = 0.62 + 0.38 * np.abs(self.normal[:, 1])  # north and south faces lighter
        self.colour = (np.array(BUILDING_COLOUR)[None, :] * shade[:, None]).astype(np.uint8)
        self.box = np.repeat(np.arange(len(boxes)), 4)  # the building of each wall
        self.offset = np.sum(self.normal * self.ends[:, :2], axis=1)  # normal . point on the wall
        # one row per wall: x0 y0 x1 y1, outward normal, normal . point, height, box, colour, 1
        self.table = np.concatenate([self.ends, self.normal, self.offset[:, None], self.height[:, None],
                                     self.box[:, None], self.colour, np.ones((len(self.ends), 1))], axis=1)
        self.grid = grid = CellGrid(network.bounds, self.CELL, self.ends, reach, rows=self.table)
        # per cell, only the walls that a camera somewhere in the cell can be in front of (a wall
        # with the whole cell behind its plane never faces the camera). Edge cells also stand
        # for the places beyond the grid, so they keep every wall within reach.
        for index, rows in enumerate(grid.cells):
            i, j = index % grid.nx, index // grid.nx
            if 0 < i < grid.nx - 1 and 0 < j < grid.ny - 1:
                cx0, cy0 = grid.x0 + i * grid.size, grid.y0 + j * grid.size
                corners = np.array([[cx0, cy0], [cx0 + grid.size, cy0], [cx0, cy0 + grid.size],
                                    [cx0 + grid.size, cy0 + grid.size]])
                facing = (corners @ rows[:, FACE_NORMAL].T - rows[:, FACE_OFFSET]).max(axis=0) > -1e-6
                grid.cells[index] = rows[facing]

    def near(self, x: float, y: float) -> np.ndarray:
        """The rows of :attr:`table` (walls) that can be within ``reach`` of (x, y)."""
        return self.grid.at(x, y)


@functools.lru_cache(maxsize=TOWN_CACHE_SIZE)
def walls_of(network: RoadNetwork) -> Walls:
    """The town's :class:`Walls`: made once per town (the few most recent towns are kept, so the
    envs of one process that share a fixed town share its walls)."""
    return Walls(network)


def panel(views: list[np.ndarray], size: int) -> np.ndarray:
    """Views side by side, each resized to ``size`` x ``size`` (gym-carla's window layout)."""
    tiles = [cv2.resize(v, (size, size), interpolation=cv2.INTER_NEAREST) for v in views]
    return np.concatenate(tiles, axis=1)


def has_display() -> bool:
    """Whether a window can open here: on Windows, or where an X11 or Wayland display is set."""
    return os.name == "nt" or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class Window:
    """The ``human`` render mode's window, opened on the first frame."""

    def __init__(self, title: str) -> None:
        if not has_display():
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
