"""Distances and contact times between vehicle bodies (rectangles in highway-env's world
frame), vectorized over many TVs: what ``min_distance`` and ``min_ttc`` are measured with.
"""

from __future__ import annotations

import numpy as np


def _edges(polygons: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start points and edge vectors of closed convex polygons (..., 4, 2)."""
    return polygons, np.roll(polygons, -1, axis=-2) - polygons


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _separated(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether convex polygons a (4, 2) and b (n, 4, 2) are apart (a separating edge normal)."""
    apart = np.zeros(b.shape[0], dtype=bool)
    for poly in (np.broadcast_to(a, b.shape), b):
        _, edge = _edges(poly)
        normal = np.stack([-edge[..., 1], edge[..., 0]], axis=-1)  # (n, 4, 2)
        pa = np.einsum("nkj,nij->nki", normal, np.broadcast_to(a, b.shape))  # (n, 4 normals, 4 points)
        pb = np.einsum("nkj,nij->nki", normal, b)
        apart |= np.any((pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1)), axis=-1)
    return apart


def _point_segment(points: np.ndarray, start: np.ndarray, edge: np.ndarray) -> np.ndarray:
    """Distances of points (n, 4, 2) to segments (n, 4, 2): shape (n, 4 points, 4 segments)."""
    rel = points[:, :, None, :] - start[:, None, :, :]
    length2 = np.maximum(np.sum(edge**2, axis=-1), 1e-12)[:, None, :]
    u = np.clip(np.einsum("npsj,nsj->nps", rel, edge) / length2, 0.0, 1.0)
    nearest = start[:, None, :, :] + u[..., None] * edge[:, None, :, :]
    return np.linalg.norm(points[:, :, None, :] - nearest, axis=-1)


def polygon_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest distance between the convex polygon a (4, 2) and each of b (n, 4, 2) [m];
    0 where they touch or overlap."""
    b = np.asarray(b, dtype=float).reshape(-1, 4, 2)
    if b.shape[0] == 0:
        return np.zeros(0)
    a_all = np.broadcast_to(np.asarray(a, dtype=float), b.shape)
    start_a, edge_a = _edges(a_all)
    start_b, edge_b = _edges(b)
    dist = np.minimum(
        _point_segment(a_all, start_b, edge_b).min(axis=(1, 2)), _point_segment(b, start_a, edge_a).min(axis=(1, 2))
    )
    return np.where(_separated(a, b), dist, 0.0)


def _ray_hits(points: np.ndarray, velocity: np.ndarray, start: np.ndarray, edge: np.ndarray) -> np.ndarray:
    """Earliest t >= 0 at which points (n, 4, 2) moving at velocity (n, 2) cross the
    segments (n, 4, 2); inf if never, shape (n,)."""
    r = velocity[:, None, None, :]
    q = start[:, None, :, :] - points[:, :, None, :]
    denom = _cross(np.broadcast_to(r, q.shape), edge[:, None, :, :])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _cross(q, edge[:, None, :, :]) / denom
        u = _cross(q, np.broadcast_to(r, q.shape)) / denom
    ok = (np.abs(denom) > 1e-12) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
    return np.where(ok, t, np.inf).min(axis=(1, 2))


def time_to_contact(a: np.ndarray, b: np.ndarray, velocity_a: np.ndarray, velocity_b: np.ndarray) -> np.ndarray:
    """Time until the convex polygon a (4, 2) touches each of b (n, 4, 2) if every body
    keeps its velocity (translation, no rotation) [s]: exact for translating convex
    polygons (a vertex of one crosses an edge of the other first). 0 if they overlap
    now, inf if they never touch."""
    b = np.asarray(b, dtype=float).reshape(-1, 4, 2)
    if b.shape[0] == 0:
        return np.zeros(0)
    relative = np.asarray(velocity_a, dtype=float)[None, :] - np.asarray(velocity_b, dtype=float).reshape(-1, 2)
    a_all = np.broadcast_to(np.asarray(a, dtype=float), b.shape)
    start_a, edge_a = _edges(a_all)
    start_b, edge_b = _edges(b)
    t = np.minimum(_ray_hits(a_all, relative, start_b, edge_b), _ray_hits(b, -relative, start_a, edge_a))
    return np.where(_separated(a, b), t, 0.0)
