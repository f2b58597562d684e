"""The planner's occupancy grids compiled (numba): the exact-mode POG factors of
:mod:`gridmpc_env.grid.occupancy` and the worst-case grid of
:mod:`gridmpc_env.grid.worst_case` on grid strips, cell by cell instead of batched numpy
calls on small arrays.

POG: a cell's factor along one axis is a Gaussian interval mass, ndtr(z_upper) - ndtr(z_lower)
(thesis 3.2.1 with the footprint dilation). The numpy form evaluates scipy's ndtr twice
for every cell of every TV, maneuver and step, although the TV's spread is a few
centimetres to decimetres and nearly every cell lies so far out that both ends round to
the same value: there the difference is exactly 0 and no ndtr is evaluated. ndtr itself
is cephes' formula on libm's erf / erfc (within 2.2e-16 of scipy's; the planner's BOG
thresholds the sums at p_th, the observation stores float32). Worst case: the numpy
form's comparisons exactly, on the same float expressions.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, vectorize

_SQRT1_2 = 0.7071067811865476
UPPER_SATURATED = 10.0
"""ndtr(z) rounds to 1.0 for z >= this (1 - ndtr(10) = 7.6e-24 < half an ulp of 1)."""
LOWER_SATURATED = -40.0
"""ndtr(z) is 0.0 for z <= this (ndtr(-40) = 3.7e-350 is below the smallest double)."""


@njit(cache=True, inline="always")
def _ndtr(a: float) -> float:
    """The standard normal CDF, cephes' ndtr: erf near 0, erfc in the tails."""
    x = a * _SQRT1_2
    z = abs(x)
    if z < _SQRT1_2:
        return 0.5 + 0.5 * math.erf(x)
    y = 0.5 * math.erfc(z)
    return 1.0 - y if x > 0 else y


@njit(cache=True, inline="always")
def _mass(lower: float, upper: float, mean: float, std: float) -> float:
    if not std > 0:  # a point mass (Sigma = 0)
        return 1.0 if lower < mean < upper else 0.0
    z_lower, z_upper = (lower - mean) / std, (upper - mean) / std
    if z_lower >= UPPER_SATURATED or z_upper <= LOWER_SATURATED:
        return 0.0  # both ends round to the same CDF value
    return _ndtr(z_upper) - _ndtr(z_lower)


@vectorize(["float64(float64, float64, float64, float64)"], cache=True)
def interval_mass_ufunc(lower: float, upper: float, mean: float, std: float) -> float:
    """P(lower < X < upper) for X ~ N(mean, std^2), elementwise with numpy broadcasting."""
    return _mass(lower, upper, mean, std)


@njit(cache=True)
def strip_factors(s_edges, d_edges, mean, std_s, std_d, lengths, widths):
    """The separable factors of every TV's footprint occupancy on grid strips.

    Args:
        s_edges: column borders per step (H, n_s + 1); d_edges: row borders (n_d + 1,).
        mean: TV centre means (n_tv, n_m, H, 4) as [s, v_s, d, v_d].
        std_s, std_d: the centre's spread per step (H,) (shared by every TV, eq. 3.8).
        lengths, widths: TV sizes (n_tv,).

    Returns:
        f_s (n_tv, n_m, H, n_s) and f_d (n_tv, n_m, H, n_d): a cell's occupancy
        probability is f_s[..., i] * f_d[..., j], as ``occupancy.footprint_factors``.
    """
    n_tv, n_m, n_h = mean.shape[0], mean.shape[1], mean.shape[2]
    n_s, n_d = s_edges.shape[1] - 1, d_edges.shape[0] - 1
    f_s = np.zeros((n_tv, n_m, n_h, n_s))
    f_d = np.zeros((n_tv, n_m, n_h, n_d))
    for t in range(n_tv):
        half_l, half_w = lengths[t] / 2, widths[t] / 2
        for m in range(n_m):
            for h in range(n_h):
                mean_s, mean_d = mean[t, m, h, 0], mean[t, m, h, 2]
                first, stop = _live_cells(s_edges[h], half_l, mean_s, std_s[h])
                for i in range(first, stop):
                    f_s[t, m, h, i] = _mass(s_edges[h, i] - half_l, s_edges[h, i + 1] + half_l, mean_s, std_s[h])
                first, stop = _live_cells(d_edges, half_w, mean_d, std_d[h])
                for j in range(first, stop):
                    f_d[t, m, h, j] = _mass(d_edges[j] - half_w, d_edges[j + 1] + half_w, mean_d, std_d[h])
    return f_s, f_d


@njit(cache=True)
def _live_cells(edges, half, mean, std):
    """The cells [first, stop) along one axis whose mass :func:`_mass` does not saturate to
    0: the dilated cells' ends rise with the index, so the saturated ones below the mean are
    a prefix and those above it a suffix, found by bisection on _mass's own tests (every
    cell with a point mass, Sigma = 0)."""
    n = edges.shape[0] - 1
    if not std > 0:
        return 0, n
    low, high = 0, n  # first cell whose upper end is not saturated below
    while low < high:
        mid = (low + high) // 2
        if (edges[mid + 1] + half - mean) / std <= LOWER_SATURATED:
            low = mid + 1
        else:
            high = mid
    first = low
    high = n  # first cell whose lower end is saturated above
    while low < high:
        mid = (low + high) // 2
        if (edges[mid] - half - mean) / std >= UPPER_SATURATED:
            high = mid
        else:
            low = mid + 1
    return first, low


@njit(cache=True)
def worst_case_strips(col0, n_s, cell_s, d_edges, s_lo, s_hi, d_lo, d_hi):
    """The worst-case grid of eq. 3.17-3.18 on grid strips: cell (h, i, j) is occupied if it
    touches any TV's box at step h, extended by half its size (Fig. 3.5).

    Args:
        col0: each step's first global column (H,); n_s: columns per strip; cell_s: the
            column width [m]; d_edges: row borders (n_d + 1,).
        s_lo, s_hi, d_lo, d_hi: the extended boxes' bounds per TV and step (n_tv, H); NaN
            covers no cell.

    Returns:
        Bool (H, n_s, n_d): the numpy form's comparisons (touching counts), cell by cell.
    """
    n_tv, n_h = s_lo.shape
    n_d = d_edges.shape[0] - 1
    occupied = np.zeros((n_h, n_s, n_d), dtype=np.bool_)
    for t in range(n_tv):
        for h in range(n_h):
            for i in range(n_s):
                # the column's borders as GridStrips.s_edges computes them
                if not ((col0[h] + i) * cell_s <= s_hi[t, h] and (col0[h] + i + 1) * cell_s >= s_lo[t, h]):
                    continue
                for j in range(n_d):
                    if d_edges[j] <= d_hi[t, h] and d_edges[j + 1] >= d_lo[t, h]:
                        occupied[h, i, j] = True
    return occupied
