"""Probabilistic occupancy of TV footprints on a grid window (thesis 3.2.1-3.2.3).

``exact`` mode: the probability that a TV's rectangle overlaps a cell. The footprint
overlaps cell [a, b) x [c, e) exactly when the TV centre lies in the cell dilated by
half the footprint, (a - L/2, b + L/2) x (c - W/2, e + W/2). With the decoupled TV
model the centre's covariance is diagonal, so that Gaussian mass is the product of two
1-D erf differences: a separable, fully vectorized grid.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

from gridmpc_env.grid.geometry import GridWindow


def interval_mass(lower: np.ndarray, upper: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """P(lower < X < upper) for X ~ N(mean, std^2), broadcast; std = 0 is a point mass.

    Shapes: ``lower``/``upper`` (..., n); ``mean``/``std`` (..., 1).
    """
    std = np.asarray(std, dtype=float)
    safe = np.where(std > 0, std, 1.0)
    gaussian = ndtr((upper - mean) / safe) - ndtr((lower - mean) / safe)
    point = ((lower < mean) & (mean < upper)).astype(float)
    return np.where(std > 0, gaussian, point)


def footprint_occupancy(
    window: GridWindow,
    mean_s: np.ndarray,
    mean_d: np.ndarray,
    std_s: np.ndarray,
    std_d: np.ndarray,
    length: np.ndarray,
    width: np.ndarray,
) -> np.ndarray:
    """Per-TV occupancy probability of every window cell, exact mode.

    All inputs broadcast to a common batch shape B (e.g. TVs x maneuvers x steps);
    the result has shape B + (n_s, n_d) with values in [0, 1].
    """
    mean_s, mean_d, std_s, std_d, length, width = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (mean_s, mean_d, std_s, std_d, length, width))
    )
    s_edges, d_edges = window.s_edges(), window.d_edges()
    half_l, half_w = length[..., None] / 2, width[..., None] / 2
    p_s = interval_mass(s_edges[:-1] - half_l, s_edges[1:] + half_l, mean_s[..., None], std_s[..., None])
    p_d = interval_mass(d_edges[:-1] - half_w, d_edges[1:] + half_w, mean_d[..., None], std_d[..., None])
    return p_s[..., :, None] * p_d[..., None, :]


def combine_tvs(per_tv: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Sum of per-TV (and per-maneuver, weighted) grids, clipped to [0, 1] (eq. 3.9-3.10).

    ``per_tv`` has shape (n_tv, ..., n_s, n_d); ``weights`` (n_tv, ...) are the maneuver
    probabilities epsilon, broadcast over the cells. Leading axes of ``weights`` are
    summed out.
    """
    if weights is None:
        total = per_tv.sum(axis=0)
    else:
        w = np.asarray(weights, dtype=float)
        total = np.tensordot(w, per_tv, axes=(list(range(w.ndim)), list(range(w.ndim))))
    return np.clip(total, 0.0, 1.0)
