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

from gridmpc_env.grid.geometry import GridStrips, GridWindow
from gridmpc_env.grid.prediction import TVPrediction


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
    grid: GridWindow | GridStrips,
    mean_s: np.ndarray,
    mean_d: np.ndarray,
    std_s: np.ndarray,
    std_d: np.ndarray,
    length: np.ndarray,
    width: np.ndarray,
) -> np.ndarray:
    """Per-TV occupancy probability of every window cell, exact mode.

    All inputs broadcast to a common batch shape B (e.g. TVs x maneuvers x steps);
    the result has shape B + (n_s, n_d) with values in [0, 1]. On :class:`GridStrips`
    the last batch axis is the step.
    """
    p_s, p_d = occupancy_factors(grid, mean_s, mean_d, std_s, std_d, length, width)
    return p_s[..., :, None] * p_d[..., None, :]


def occupancy_factors(
    grid: GridWindow | GridStrips,
    mean_s: np.ndarray,
    mean_d: np.ndarray,
    std_s: np.ndarray,
    std_d: np.ndarray,
    length: np.ndarray,
    width: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The separable factors of :func:`footprint_occupancy`: P(overlap along s) per column,
    shape B + (n_s,), and along d per row, B + (n_d,); the cell value is their product."""
    mean_s, mean_d, std_s, std_d, length, width = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (mean_s, mean_d, std_s, std_d, length, width))
    )
    s_edges, d_edges = grid.s_edges(), grid.d_edges()
    half_l, half_w = length[..., None] / 2, width[..., None] / 2
    p_s = interval_mass(s_edges[..., :-1] - half_l, s_edges[..., 1:] + half_l, mean_s[..., None], std_s[..., None])
    p_d = interval_mass(d_edges[:-1] - half_w, d_edges[1:] + half_w, mean_d[..., None], std_d[..., None])
    return p_s, p_d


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


THESIS_MIN_STD_CELLS = 1e-3
"""Smallest std used by the thesis-mode pdf [cells]; Sigma_0 = 0 would divide by zero."""


def footprint_density_thesis(
    grid: GridWindow | GridStrips,
    mean_s: np.ndarray,
    mean_d: np.ndarray,
    std_s: np.ndarray,
    std_d: np.ndarray,
    length: np.ndarray,
    width: np.ndarray,
) -> np.ndarray:
    """The thesis' construction (Fig. 3.2): the 2-D Gaussian pdf of eq. 3.3, in cell units,
    with its maximum spread over the TV footprint.

    A cell whose centre lies within the footprint gets the pdf's peak; outside, the pdf
    falls off with the cell centre's distance to the footprint. Values are densities
    [1/cell^2], not probabilities: the thesis' p_th = 15 is in these units.
    Shapes as in :func:`footprint_occupancy`.
    """
    f_s, f_d = density_factors_thesis(grid, mean_s, mean_d, std_s, std_d, length, width)
    return f_s[..., :, None] * f_d[..., None, :]


def density_factors_thesis(
    grid: GridWindow | GridStrips,
    mean_s: np.ndarray,
    mean_d: np.ndarray,
    std_s: np.ndarray,
    std_d: np.ndarray,
    length: np.ndarray,
    width: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The separable factors of :func:`footprint_density_thesis` (diagonal covariance)."""
    mean_s, mean_d, std_s, std_d, length, width = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (mean_s, mean_d, std_s, std_d, length, width))
    )
    s_edges, d_edges = grid.s_edges(), grid.d_edges()
    s_centres = (s_edges[..., :-1] + s_edges[..., 1:]) / 2
    d_centres = (d_edges[:-1] + d_edges[1:]) / 2
    sig_s = np.maximum(std_s / grid.cell_s, THESIS_MIN_STD_CELLS)[..., None]
    sig_d = np.maximum(std_d / grid.cell_d, THESIS_MIN_STD_CELLS)[..., None]
    gap_s = np.maximum(np.abs(s_centres - mean_s[..., None]) - length[..., None] / 2, 0.0) / grid.cell_s
    gap_d = np.maximum(np.abs(d_centres - mean_d[..., None]) - width[..., None] / 2, 0.0) / grid.cell_d
    f_s = np.exp(-0.5 * (gap_s / sig_s) ** 2) / (np.sqrt(2 * np.pi) * sig_s)
    f_d = np.exp(-0.5 * (gap_d / sig_d) ** 2) / (np.sqrt(2 * np.pi) * sig_d)
    return f_s, f_d


def _factors(grid, prediction: TVPrediction, lengths, widths, mode: str) -> tuple[np.ndarray, np.ndarray]:
    build = occupancy_factors if mode == "exact" else density_factors_thesis
    mean = prediction.mean
    return build(
        grid,
        mean[..., 0],
        mean[..., 2],
        prediction.std_s[None, None, :],
        prediction.std_d[None, None, :],
        np.asarray(lengths, dtype=float)[:, None, None],
        np.asarray(widths, dtype=float)[:, None, None],
    )


def per_tv_grids(
    grid: GridWindow | GridStrips,
    prediction: TVPrediction,
    lengths: np.ndarray,
    widths: np.ndarray,
    mode: str = "exact",
) -> np.ndarray:
    """Occupancy of every TV, maneuver and step, shape (n_tv, n_m, H + 1, n_s, n_d).

    On :class:`GridStrips` the strips must hold one strip per prediction step (H + 1).
    """
    f_s, f_d = _factors(grid, prediction, lengths, widths, mode)
    return f_s[..., :, None] * f_d[..., None, :]


def probabilistic_grid(
    grid: GridWindow | GridStrips,
    prediction: TVPrediction,
    lengths: np.ndarray,
    widths: np.ndarray,
    mode: str = "exact",
) -> np.ndarray:
    """The POG of every step, shape (H + 1, n_s, n_d): TVs summed (eq. 3.9), maneuvers
    weighted by their probabilities (eq. 3.10). Exact mode clips to [0, 1]; thesis mode
    keeps the densities. Each per-TV grid is an outer product, so the weighted sum is one
    batched matrix product over (TV, maneuver) per step."""
    n_steps = prediction.mean.shape[2]
    if prediction.mean.shape[0] == 0:
        return np.zeros((n_steps, grid.n_s, grid.n_d))
    f_s, f_d = _factors(grid, prediction, lengths, widths, mode)
    weighted = f_s * prediction.weights[:, :, None, None]
    total = np.einsum("tmhi,tmhj->hij", weighted, f_d, optimize=True)
    return np.clip(total, 0.0, 1.0) if mode == "exact" else total


def binary_grid(pog: np.ndarray, p_threshold: float) -> np.ndarray:
    """The BOG of eq. 3.11: True (occupied, inadmissible) where p >= p_th."""
    return pog >= p_threshold
