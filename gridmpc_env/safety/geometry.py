"""Distances and contact times between vehicle bodies (rectangles in highway-env's world
frame): what ``min_distance`` and ``min_ttc`` are measured with, at every integration
sub-step. A compiled kernel (numba): the env calls it for the nearest TVs at every
sub-step, where numpy's per-call overhead on 4 x 4 point-edge pairs dominated the step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _cross(ax: float, ay: float, bx: float, by: float) -> float:
    return ax * by - ay * bx


@njit(cache=True)
def _separated(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the convex polygons a and b (4, 2) are apart: an edge normal of either
    separates their projections."""
    for poly in (a, b):
        for i in range(4):
            j = (i + 1) % 4
            nx, ny = poly[i, 1] - poly[j, 1], poly[j, 0] - poly[i, 0]
            lo_a = hi_a = a[0, 0] * nx + a[0, 1] * ny
            lo_b = hi_b = b[0, 0] * nx + b[0, 1] * ny
            for k in range(1, 4):
                pa = a[k, 0] * nx + a[k, 1] * ny
                pb = b[k, 0] * nx + b[k, 1] * ny
                lo_a, hi_a = min(lo_a, pa), max(hi_a, pa)
                lo_b, hi_b = min(lo_b, pb), max(hi_b, pb)
            if hi_a < lo_b or hi_b < lo_a:
                return True
    return False


@njit(cache=True)
def _point_segment(px: float, py: float, qx: float, qy: float, ex: float, ey: float) -> float:
    length2 = max(ex * ex + ey * ey, 1e-12)
    u = min(max(((px - qx) * ex + (py - qy) * ey) / length2, 0.0), 1.0)
    return math.hypot(px - qx - u * ex, py - qy - u * ey)


@njit(cache=True)
def _ray_hit(points: np.ndarray, vx: float, vy: float, poly: np.ndarray) -> float:
    """Earliest t >= 0 at which a vertex of ``points`` moving at (vx, vy) crosses an edge of
    ``poly`` (inf if never)."""
    best = np.inf
    for p in range(4):
        for i in range(4):
            j = (i + 1) % 4
            ex, ey = poly[j, 0] - poly[i, 0], poly[j, 1] - poly[i, 1]
            denom = _cross(vx, vy, ex, ey)
            if abs(denom) < 1e-12:
                continue
            qx, qy = poly[i, 0] - points[p, 0], poly[i, 1] - points[p, 1]
            t = _cross(qx, qy, ex, ey) / denom
            u = _cross(qx, qy, vx, vy) / denom
            if t >= 0.0 and 0.0 <= u <= 1.0 and t < best:
                best = t
    return best


@njit(cache=True)
def _pair(a: np.ndarray, b: np.ndarray, vx: float, vy: float) -> tuple[float, float]:
    if not _separated(a, b):
        return 0.0, 0.0
    distance = np.inf
    for first, second in ((a, b), (b, a)):
        for p in range(4):
            for i in range(4):
                j = (i + 1) % 4
                d = _point_segment(
                    first[p, 0], first[p, 1], second[i, 0], second[i, 1],
                    second[j, 0] - second[i, 0], second[j, 1] - second[i, 1],
                )  # fmt: skip
                distance = min(distance, d)
    time = min(_ray_hit(a, vx, vy, b), _ray_hit(b, -vx, -vy, a))
    return distance, time


@njit(cache=True)
def _pairs(a: np.ndarray, b: np.ndarray, relative: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = b.shape[0]
    distance, time = np.empty(n), np.empty(n)
    for k in range(n):
        distance[k], time[k] = _pair(a, b[k], relative[k, 0], relative[k, 1])
    return distance, time


def distance_and_contact_time(
    a: np.ndarray, b: np.ndarray, velocity_a: np.ndarray, velocity_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Smallest distance [m] between the convex polygon a (4, 2) and each of b (n, 4, 2),
    0 where they touch or overlap, and the time until they touch if every body keeps its
    velocity (translation, no rotation) [s]: exact for translating convex polygons (a
    vertex of one crosses an edge of the other first); 0 if they overlap now, inf if never."""
    b = np.ascontiguousarray(b, dtype=float).reshape(-1, 4, 2)
    relative = np.asarray(velocity_a, dtype=float)[None, :] - np.asarray(velocity_b, dtype=float).reshape(-1, 2)
    return _pairs(np.ascontiguousarray(a, dtype=float), b, np.ascontiguousarray(relative))


def polygon_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest distance between the convex polygon a (4, 2) and each of b (n, 4, 2) [m]."""
    b = np.asarray(b, dtype=float).reshape(-1, 4, 2)
    return distance_and_contact_time(a, b, np.zeros(2), np.zeros((b.shape[0], 2)))[0]


def time_to_contact(a: np.ndarray, b: np.ndarray, velocity_a: np.ndarray, velocity_b: np.ndarray) -> np.ndarray:
    """Time until the convex polygon a (4, 2) touches each of b (n, 4, 2) at constant velocities [s]."""
    return distance_and_contact_time(a, b, velocity_a, velocity_b)[1]
