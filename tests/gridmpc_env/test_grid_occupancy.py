"""POG (thesis 3.2): exact mode against numerical integration, mass, symmetry, eq. 3.8,
maneuver weighting (eq. 3.10), thesis mode, BOG (eq. 3.11)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, stats

from gridmpc_env.config import TVModelConfig
from gridmpc_env.grid import (
    GridSettings,
    TVPrediction,
    binary_grid,
    covariance_sequence,
    footprint_density_thesis,
    footprint_occupancy,
    maneuver_references,
    per_tv_grids,
    predict_tvs,
    probabilistic_grid,
    window_around,
)
from gridmpc_env.tv_model import TVDynamics

DYN = TVDynamics.from_config(TVModelConfig(), 0.2)
WINDOW = window_around(20.0, GridSettings(range_back=10.0, range_front=20.0), 7.0)


def test_exact_pog_equals_numerical_integration() -> None:
    mean_s, mean_d, std_s, std_d, length, width = 21.13, 2.07, 0.8, 0.3, 5.0, 2.0
    grid = footprint_occupancy(WINDOW, mean_s, mean_d, std_s, std_d, length, width)
    pdf = stats.multivariate_normal([mean_s, mean_d], np.diag([std_s**2, std_d**2])).pdf
    s_edges, d_edges = WINDOW.s_edges(), WINDOW.d_edges()
    rng = np.random.default_rng(0)
    cells = [
        (int(i), int(j)) for i, j in zip(rng.integers(0, WINDOW.n_s, 25), rng.integers(0, WINDOW.n_d, 25), strict=False)
    ]
    cells += [(int(np.argmax(grid.max(axis=1))), 8), (26, 2), (33, 4)]  # the peak and the flanks
    for i, j in cells:
        # independent: integrate the centre's density over the cell dilated by the footprint
        value, _ = integrate.dblquad(
            lambda d, s: pdf([s, d]),
            s_edges[i] - length / 2,
            s_edges[i + 1] + length / 2,
            d_edges[j] - width / 2,
            d_edges[j + 1] + width / 2,
            epsabs=1e-10,
        )
        assert grid[i, j] == pytest.approx(value, abs=1e-6), (i, j)


def test_exact_pog_mass_and_symmetry() -> None:
    # The mass is the expected number of cells the footprint overlaps: (L / c_s + 1)(W / c_d + 1).
    grid = footprint_occupancy(WINDOW, 20.1, 3.4, 0.6, 0.2, 5.0, 2.0)
    assert grid.sum() == pytest.approx((5.0 / 0.5 + 1) * (2.0 / 0.25 + 1), rel=1e-6)
    assert grid.max() <= 1.0 and grid.min() >= 0.0
    # A mean on a cell border gives a grid symmetric about that border.
    sym = footprint_occupancy(WINDOW, 20.0, 3.5, 0.6, 0.2, 5.0, 2.0)
    i0 = round((20.0 - WINDOW.s0) / 0.5)
    j0 = round(3.5 / 0.25)
    block = sym[i0 - 12 : i0 + 12, j0 - 8 : j0 + 8]
    np.testing.assert_allclose(block, block[::-1, ::-1], atol=1e-12)


def test_exact_pog_without_uncertainty_is_the_footprint() -> None:
    grid = footprint_occupancy(WINDOW, 20.1, 3.4, 0.0, 0.0, 5.0, 2.0)
    assert set(np.unique(grid)) == {0.0, 1.0}
    assert grid.sum() == (5.0 / 0.5 + 1) * (2.0 / 0.25 + 1)


def test_covariance_follows_eq_3_8_and_grows() -> None:
    cov = covariance_sequence(DYN, 12)
    acl = DYN.a + DYN.b @ DYN.k
    q = DYN.b @ np.diag(DYN.noise_std**2) @ DYN.b.T
    assert np.all(cov[0] == 0)
    for h in range(12):
        np.testing.assert_allclose(cov[h + 1], acl @ cov[h] @ acl.T + q, atol=1e-15)
    assert np.all(np.diff(cov[:, 0, 0]) > 0) and np.all(np.diff(cov[:, 2, 2]) > 0)
    # Monte Carlo of the error dynamics eq. 3.7 (independent of the recursion)
    rng = np.random.default_rng(0)
    e = np.zeros((20000, 4))
    for _ in range(12):
        e = e @ acl.T - rng.normal(0, DYN.noise_std, (20000, 2)) @ DYN.b.T
    np.testing.assert_allclose(np.cov(e.T)[[0, 2], [0, 2]], cov[12][[0, 2], [0, 2]], rtol=0.05)


def _prediction(weights) -> TVPrediction:
    states = np.array([[30.0, 27.0, 1.75, 0.0]])
    refs = maneuver_references(states, np.array([5.25]), 3.5, 2)
    return predict_tvs(states, refs, np.array([weights]), DYN, 12)


def test_maneuver_weighting_is_the_weighted_sum() -> None:
    pred = _prediction([0.8, 0.2])
    lk_only = pred._replace(weights=np.array([[1.0, 0.0]]))
    lc_only = pred._replace(weights=np.array([[0.0, 1.0]]))
    size = (np.array([5.0]), np.array([2.0]))
    weighted = probabilistic_grid(WINDOW, pred, *size)
    expected = 0.8 * probabilistic_grid(WINDOW, lk_only, *size) + 0.2 * probabilistic_grid(WINDOW, lc_only, *size)
    np.testing.assert_allclose(weighted, expected, atol=1e-12)
    per = per_tv_grids(WINDOW, pred, *size)
    np.testing.assert_allclose(weighted, np.clip(np.tensordot(pred.weights[0], per[0], 1), 0, 1), atol=1e-12)


def test_prediction_lane_change_moves_towards_target_within_bounds() -> None:
    pred = _prediction([0.8, 0.2])
    lk, lc = pred.mean[0, 0], pred.mean[0, 1]
    assert np.allclose(lk[:, 2], 1.75) and np.all(np.diff(lc[:, 2]) > 0)
    lateral_accel = np.diff(lc[:, 3]) / 0.2
    assert lateral_accel.max() <= DYN.u_max[1] + 1e-12  # the saturated LQR of the env


def test_bog_thresholds_and_separates_the_maneuver_weights() -> None:
    """p_th = 0.3 (docs/architecture.md): the LK mean (weight 0.8) is avoided, the LC branch (0.2) is not."""
    pred = _prediction([0.8, 0.2])
    window = window_around(95.0, GridSettings(range_back=20.0, range_front=20.0), 7.0)
    pog = probabilistic_grid(window, pred, np.array([5.0]), np.array([2.0]))
    bog = binary_grid(pog, 0.3)
    step = 12
    s_tv, d_lc = pred.mean[0, 1, step, 0], pred.mean[0, 1, step, 2]
    assert d_lc > 2.0  # the LC branch has moved left
    lk_cell = window.cell_of(s_tv, 1.0, GridSettings())  # covered by the LK branch (and LC)
    lc_cell = window.cell_of(s_tv, d_lc + 0.9, GridSettings())  # only the LC branch reaches up here
    assert pog[step, lk_cell[0], lk_cell[1]] > 0.79 and bog[step, lk_cell[0], lk_cell[1]]
    assert pog[step, lc_cell[0], lc_cell[1]] == pytest.approx(0.2, abs=0.02)
    assert not bog[step, lc_cell[0], lc_cell[1]]
    assert np.array_equal(bog, pog >= 0.3)


def test_thesis_mode_spreads_the_pdf_peak_over_the_footprint() -> None:
    dens = footprint_density_thesis(WINDOW, 20.0, 3.5, 0.5, 0.25, 5.0, 2.0)
    peak = 1.0 / (2 * np.pi * (0.5 / 0.5) * (0.25 / 0.25))  # pdf maximum in cell units
    s_c = WINDOW.s_edges()[:-1] + 0.25
    d_c = WINDOW.d_edges()[:-1] + 0.125
    inside = (np.abs(s_c - 20.0) < 2.5)[:, None] & (np.abs(d_c - 3.5) < 1.0)[None, :]
    np.testing.assert_allclose(dens[inside], peak)
    assert dens[~inside].max() < peak
    # and it decays with the distance from the footprint
    row = dens[:, 14]
    right = np.flatnonzero(s_c > 22.5)
    assert np.all(np.diff(row[right]) <= 0)
