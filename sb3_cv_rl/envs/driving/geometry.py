"""Plane geometry of the driving world, in one place: angles, boxes, point-to-segment distances,
ray casting against segments, and the grid of cells that finds the segments near a point. Pure
numpy, nothing of the world's state."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


_BOX_OFFSETS: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = {}  # corner offsets by size


def box_corners(x: np.ndarray, y: np.ndarray, heading: np.ndarray, length: float,
                width: float) -> np.ndarray:
    """(N, 4, 2) corners of boxes centred at (x, y) facing ``heading``: front-left, front-right,
    rear-right, rear-left."""
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    offsets = _BOX_OFFSETS.get((length, width))
    if offsets is None:
        offsets = _BOX_OFFSETS[length, width] = (
            np.array([length / 2, length / 2, -length / 2, -length / 2]),
            np.array([width / 2, -width / 2, -width / 2, width / 2]))
    lx, ly = offsets
    out = np.empty((len(x), 4, 2))
    out[..., 0] = x[:, None] + lx * c - ly * s
    out[..., 1] = y[:, None] + lx * s + ly * c
    return out


def point_segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """(P, S) distances from points (P, 2) to segments (S, 4)."""
    p0, p1 = segments[None, :, :2], segments[None, :, 2:]
    e = p1 - p0
    rel = points[:, None, :] - p0
    t = np.clip(np.sum(rel * e, axis=2) / np.maximum(np.sum(e * e, axis=2), 1e-12), 0.0, 1.0)
    closest = p0 + t[..., None] * e
    return np.hypot(*(points[:, None, :] - closest).transpose(2, 0, 1))


_INDEX = np.arange(4096)  # sliced instead of a new np.arange per call
_RAY_DIRECTIONS: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # cos, sin of k * 2 pi / n, by n


def _ray_directions(n_rays: int) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of the ray angles ``k * 2 pi / n_rays`` from the first ray, made once per count."""
    table = _RAY_DIRECTIONS.get(n_rays)
    if table is None:
        angles = np.arange(n_rays) * (2 * math.pi / n_rays)
        table = _RAY_DIRECTIONS[n_rays] = (np.cos(angles), np.sin(angles))
    return table


def cast_rays(origin: tuple[float, float], first_angle: float, n_rays: int, max_range: float,
              segments: np.ndarray) -> np.ndarray:
    """Distances of ``n_rays`` rays from ``origin`` (angles ``first_angle + k * 2 pi / n_rays``) to
    the nearest of ``segments`` (S, 4), capped at ``max_range``.

    Each segment is intersected only with the rays inside the angle it spans as seen from the
    origin, so the work grows with rays + segments, not rays x segments. (Few numpy calls on
    small arrays: at this size each call's fixed cost, not its arithmetic, is the time.)
    """
    out = np.empty(n_rays)  # np.full, less its Python-level wrapper
    out.fill(max_range)
    n_segments = len(segments)
    if n_segments == 0:
        return out
    ox, oy = origin
    rel = segments - (ox, oy, ox, oy)  # both ends relative to the origin
    x0, y0 = rel[:, 0], rel[:, 1]
    edge = rel[:, 2:] - rel[:, :2]
    ex, ey = edge[:, 0], edge[:, 1]
    ends = np.arctan2(rel[:, 1::2], rel[:, 0::2])  # (S, 2) angles of both ends
    a0 = ends[:, 0]
    span = wrap_angle(ends[:, 1] - a0)
    start = a0 + np.minimum(span, 0.0) - first_angle
    step = 2 * math.pi / n_rays
    k0 = np.ceil(start / step)
    counts = (np.floor((start + np.abs(span)) / step) - k0 + 1).astype(np.int64)
    np.maximum(counts, 0, out=counts)
    ends_count = np.add.accumulate(counts)
    total = int(ends_count[-1])
    if total == 0:
        return out
    index = _INDEX if max(n_segments, total) <= len(_INDEX) else np.arange(max(n_segments, total))
    seg = index[:n_segments].repeat(counts)
    # ray index of each (segment, ray) pair: k0 of its segment plus its rank within the segment
    k = index[:total] - (ends_count - counts - k0.astype(np.int64)).repeat(counts)
    ray = k % n_rays
    # the ray direction d of a pair is the first ray's (c, s) turned by the ray's own angle, a
    # table lookup: d = (c cos_k - s sin_k, s cos_k + c sin_k). Then d x edge, the denominator,
    # is cos_k (c ey - s ex) - sin_k (s ey + c ex), two numbers per segment.
    cos_k, sin_k = _ray_directions(n_rays)
    c, s = math.cos(first_angle), math.sin(first_angle)
    along_cos, along_sin = c * ey - s * ex, s * ey + c * ex
    den = cos_k.take(ray) * along_cos.take(seg) - sin_k.take(ray) * along_sin.take(seg)
    num = (x0 * ey - y0 * ex).take(seg)
    # t = num / den, kept only ahead of the origin (t > 0: num and den of one sign, neither 0)
    t = np.empty(total)
    t.fill(np.inf)
    np.divide(num, den, out=t, where=num * den > 0.0)
    np.minimum.at(out, ray, t)
    return out


class CellGrid:
    """A grid of square cells over a town's bounds that keeps, per cell, the rows of a table
    (segments, walls) that can matter to a point anywhere in the cell: those whose segment comes
    within ``reach`` of the cell's centre plus half its diagonal. A point outside the bounds
    takes the nearest edge cell.

    :param bounds: (x0, y0, x1, y1) [m].
    :param size: [m] side of a cell.
    :param segments: (S, 4) x0 y0 x1 y1 of each row's segment.
    :param reach: [m] how far from a point a segment still matters.
    :param rows: (S, K) what to keep per cell (default: the segments themselves).
    """

    def __init__(self, bounds: Sequence[float], size: float, segments: np.ndarray, reach: float,
                 rows: np.ndarray | None = None) -> None:
        x0, y0, x1, y1 = (float(b) for b in bounds)
        self.x0, self.y0, self.size = x0, y0, size
        self.nx = int(math.ceil((x1 - x0) / size))
        self.ny = int(math.ceil((y1 - y0) / size))
        centres = np.stack(np.meshgrid(x0 + (np.arange(self.nx) + 0.5) * size,
                                       y0 + (np.arange(self.ny) + 0.5) * size), axis=-1)
        distance = point_segment_distance(centres.reshape(-1, 2), segments)
        table = segments if rows is None else rows
        limit = reach + size / math.sqrt(2)
        #: per cell, row-major from (x0, y0): the rows of ``rows`` within reach
        self.cells: list[np.ndarray] = [table[row <= limit] for row in distance]

    def index(self, x: float, y: float) -> int:
        """The cell of the point (x, y), the nearest edge cell outside the bounds."""
        i = min(max(int((x - self.x0) // self.size), 0), self.nx - 1)
        j = min(max(int((y - self.y0) // self.size), 0), self.ny - 1)
        return j * self.nx + i

    def at(self, x: float, y: float) -> np.ndarray:
        """The rows kept for the cell of (x, y)."""
        return self.cells[self.index(x, y)]
