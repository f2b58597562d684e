"""Probabilistic occupancy of TV footprints on a grid window (thesis 3.2.1-3.2.3).

``exact`` mode: the probability that a TV's rectangle overlaps a cell. The footprint
overlaps cell [a, b) x [c, e) exactly when the TV centre lies in the cell dilated by
half the footprint, (a - L/2, b + L/2) x (c - W/2, e + W/2). With the decoupled TV
model the centre's covariance is diagonal, so that Gaussian mass is the product of two
1-D erf differences: a separable, fully vectorized grid.
"""

from __future__ import annotations

import numpy as np

from gridmpc_env.grid.geometry import GridStrips, GridWindow
from gridmpc_env.grid.occupancy_kernel import interval_mass_ufunc, strip_factors
from gridmpc_env.grid.prediction import TVPrediction


def interval_mass(lower: np.ndarray, upper: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """P(lower < X < upper) for X ~ N(mean, std^2), broadcast; std = 0 is a point mass.

    Shapes: ``lower``/``upper`` (..., n); ``mean``/``std`` (..., 1). Compiled
    (:mod:`gridmpc_env.grid.occupancy_kernel`): the cells far from the mean cost no CDF.
    """
    return interval_mass_ufunc(lower, upper, mean, std)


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
    f_s, f_d = footprint_factors(grid, mean_s, mean_d, std_s, std_d, length, width, "exact")
    return f_s[..., :, None] * f_d[..., None, :]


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
    f_s, f_d = footprint_factors(grid, mean_s, mean_d, std_s, std_d, length, width, "thesis")
    return f_s[..., :, None] * f_d[..., None, :]


THESIS_MIN_STD_CELLS = 1e-3
"""Smallest std used by the thesis-mode pdf [cells]; Sigma_0 = 0 would divide by zero."""


def footprint_factors(
    grid: GridWindow | GridStrips,
    mean_s: np.ndarray,
    mean_d: np.ndarray,
    std_s: np.ndarray,
    std_d: np.ndarray,
    length: np.ndarray,
    width: np.ndarray,
    mode: str = "exact",
) -> tuple[np.ndarray, np.ndarray]:
    """The separable factors of a footprint grid: one value per column, shape B + (n_s,),
    and per row, B + (n_d,); a cell's value is their product (the covariance is diagonal)."""
    mean_s, mean_d, std_s, std_d, length, width = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (mean_s, mean_d, std_s, std_d, length, width))
    )
    f_s = _axis_factor(grid.s_edges(), mean_s, std_s, length / 2, grid.cell_s, mode)
    f_d = _axis_factor(grid.d_edges(), mean_d, std_d, width / 2, grid.cell_d, mode)
    return f_s, f_d


def _axis_factor(edges, mean, std, half, cell: float, mode: str) -> np.ndarray:
    """Along one axis: exact, P(the footprint overlaps the cell), i.e. the centre's mass
    over the cell dilated by the half size; thesis, the 1-D pdf in cell units at the cell
    centre's distance beyond the footprint (flat over the footprint)."""
    mean, std, half = mean[..., None], std[..., None], half[..., None]
    if mode == "exact":
        return interval_mass(edges[..., :-1] - half, edges[..., 1:] + half, mean, std)
    centres = (edges[..., :-1] + edges[..., 1:]) / 2
    sigma = np.maximum(std / cell, THESIS_MIN_STD_CELLS)
    gap = np.maximum(np.abs(centres - mean) - half, 0.0) / cell
    return np.exp(-0.5 * (gap / sigma) ** 2) / (np.sqrt(2 * np.pi) * sigma)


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


def _factors(grid, prediction: TVPrediction, lengths, widths, mode: str) -> tuple[np.ndarray, np.ndarray]:
    mean = prediction.mean
    return footprint_factors(
        grid,
        mean[..., 0],
        mean[..., 2],
        prediction.std_s[None, None, :],
        prediction.std_d[None, None, :],
        np.asarray(lengths, dtype=float)[:, None, None],
        np.asarray(widths, dtype=float)[:, None, None],
        mode,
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
    if mode == "exact" and isinstance(grid, GridStrips):  # the planner's case, compiled
        f_s, f_d = strip_factors(grid.s_edges(), grid.d_edges(), prediction.mean, prediction.std_s, prediction.std_d,
                                 np.asarray(lengths, dtype=float), np.asarray(widths, dtype=float))  # fmt: skip
    else:
        f_s, f_d = _factors(grid, prediction, lengths, widths, mode)
    weighted = f_s * prediction.weights[:, :, None, None]
    n_tm, (n_h, n_s), n_d = weighted.shape[0] * weighted.shape[1], weighted.shape[2:], f_d.shape[-1]
    # einsum("tmhi,tmhj->hij") as the batched matmul its optimizer picks, without the path search
    total = np.matmul(
        weighted.reshape(n_tm, n_h, n_s).transpose(1, 2, 0), f_d.reshape(n_tm, n_h, n_d).transpose(1, 0, 2)
    )
    return np.clip(total, 0.0, 1.0) if mode == "exact" else total


def binary_grid(pog: np.ndarray, p_threshold: float) -> np.ndarray:
    """The BOG of eq. 3.11: True (occupied, inadmissible) where p >= p_th."""
    return pog >= p_threshold
