"""Bresenham's line algorithm (thesis 3.4.1): the textbook loop and a vectorized batch.

The batch form is the closed form of the same integer algorithm: along the major axis
the line takes one cell per step, and after t steps the minor coordinate has moved
floor((2 |d_minor| t + |d_major|) / (2 |d_major|)) cells (ties go to the next cell,
exactly as the textbook error test ``2 e <= dx`` does).
"""

from __future__ import annotations

import functools

import numpy as np


def bresenham(x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
    """Cells of the 8-connected line from (x0, y0) to (x1, y1), endpoints included, (n, 2).

    The all-octant integer form (Bresenham 1965, as in most textbooks).

    Example:
        >>> bresenham(0, 0, 4, 2).tolist()
        [[0, 0], [1, 1], [2, 1], [3, 2], [4, 2]]
    """
    dx, sx = abs(x1 - x0), (1 if x0 < x1 else -1)
    dy, sy = -abs(y1 - y0), (1 if y0 < y1 else -1)
    err = dx + dy
    cells = []
    while True:
        cells.append((x0, y0))
        if x0 == x1 and y0 == y1:
            return np.array(cells, dtype=np.int64)
        e2 = 2 * err
        if e2 >= dy:
            err += dy
            x0 += sx
        if e2 <= dx:
            err += dx
            y0 += sy


def bresenham_batch(starts: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cells of many lines at once, identical to :func:`bresenham` for each line.

    Args:
        starts, ends: integer cell coordinates, shape (..., 2).

    Returns:
        ``cells`` of shape (..., n, 2) and ``valid`` of shape (..., n), where n is the
        longest line's cell count; entries past a line's end repeat its end cell and are
        marked invalid.
    """
    starts = np.asarray(starts, dtype=np.int64)
    ends = np.asarray(ends, dtype=np.int64)
    delta = ends - starts
    a = np.abs(delta[..., 0])
    b = np.abs(delta[..., 1])
    major = np.maximum(a, b)
    n = int(major.max(initial=0)) + 1
    t = np.arange(n)
    t_b = np.broadcast_to(t, (*major.shape, n))
    valid = t_b <= major[..., None]
    t_c = np.minimum(t_b, major[..., None])
    x_major = (a >= b)[..., None]
    safe_a = np.maximum(a, 1)[..., None]
    safe_b = np.maximum(b, 1)[..., None]
    minor_x_major = (2 * b[..., None] * t_c + a[..., None]) // (2 * safe_a)
    minor_y_major = (2 * a[..., None] * t_c + b[..., None]) // (2 * safe_b)
    step_x = np.where(x_major, t_c, minor_y_major)
    step_y = np.where(x_major, minor_x_major, t_c)
    sign = np.sign(delta)
    x = starts[..., 0, None] + sign[..., 0, None] * step_x
    y = starts[..., 1, None] + sign[..., 1, None] * step_y
    return np.stack([x, y], axis=-1), valid


TABLE_REACH = 64
"""Lines spanning at most this many cells per axis use a precomputed offset table."""


@functools.cache
def flat_offsets(n_d: int) -> np.ndarray:
    """Flat cell offsets (dx * n_d + dy) of every line from (0, 0) to (dx, dy), dx >= 0,
    |dy| <= TABLE_REACH, padded with the end cell: shape (R + 1, 2 R + 1, R + 1)."""
    r = TABLE_REACH
    dx, dy = np.meshgrid(np.arange(r + 1), np.arange(-r, r + 1), indexing="ij")
    ends = np.stack([dx, dy], axis=-1)
    cells, _ = bresenham_batch(np.zeros_like(ends), ends)  # invalid tail repeats the end cell
    table = cells[..., 0] * n_d + cells[..., 1]
    table.setflags(write=False)
    return table


def lines_free(free: np.ndarray, layer: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Whether every cell of each line is free.

    Args:
        free: boolean grids, shape (H, n_s, n_d); True = admissible.
        layer: which grid each line is drawn on, integer array of the lines' batch shape.
        starts, ends: (..., 2) cell indices inside the grid.

    Returns:
        Boolean array of the lines' batch shape.
    """
    _, n_s, n_d = free.shape
    starts = np.asarray(starts, dtype=np.int64)
    ends = np.asarray(ends, dtype=np.int64)
    delta = ends - starts
    layer = np.broadcast_to(np.asarray(layer), delta.shape[:-1])
    flat = free.reshape(-1)
    if delta.size and delta[..., 0].min() >= 0 and np.abs(delta).max() <= TABLE_REACH:
        n = int(np.abs(delta).max()) + 1
        offsets = flat_offsets(n_d)[delta[..., 0], delta[..., 1] + TABLE_REACH, :n]
        base = (layer * n_s + starts[..., 0]) * n_d + starts[..., 1]
        return np.asarray(flat[base[..., None] + offsets].all(axis=-1))
    cells, valid = bresenham_batch(starts, ends)
    h = np.broadcast_to(layer[..., None], valid.shape)
    ok = free[h, cells[..., 0], cells[..., 1]]
    return np.asarray(np.all(ok | ~valid, axis=-1))
