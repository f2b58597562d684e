"""The compiled occupancy factors against scipy's ndtr: the same masses within 2 ulps of 1,
the tails where no CDF is evaluated exactly scipy's values, point masses, broadcasting,
and the strips' POG as the numpy form builds it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import ndtr

from gridmpc_env.grid import GridSettings, TVPrediction, probabilistic_grid
from gridmpc_env.grid.geometry import GridStrips
from gridmpc_env.grid.occupancy import _factors, interval_mass
from gridmpc_env.grid.occupancy_kernel import LOWER_SATURATED, UPPER_SATURATED, strip_factors


def reference_mass(lower, upper, mean, std):
    """The numpy form the kernel replaced: scipy's ndtr at both ends."""
    std = np.asarray(std, dtype=float)
    safe = np.where(std > 0, std, 1.0)
    gaussian = ndtr((upper - mean) / safe) - ndtr((lower - mean) / safe)
    return np.where(std > 0, gaussian, ((lower < mean) & (mean < upper)).astype(float))


def test_interval_mass_matches_scipy_everywhere() -> None:
    rng = np.random.default_rng(3)
    mean = rng.normal(0.0, 3.0, (4000, 1))
    std = rng.choice([0.0, 1e-3, 0.05, 0.3, 2.0], (4000, 1))
    edges = np.sort(rng.normal(0.0, 4.0, (4000, 2)), axis=1)
    got = interval_mass(edges[:, :1], edges[:, 1:], mean, std)
    want = reference_mass(edges[:, :1], edges[:, 1:], mean, std)
    assert got.shape == want.shape == (4000, 1)
    np.testing.assert_allclose(got, want, rtol=0, atol=4.5e-16)
    assert np.array_equal(got[std == 0], want[std == 0])  # point masses exactly


@pytest.mark.parametrize("z", [UPPER_SATURATED, UPPER_SATURATED + 0.5, 25.0, LOWER_SATURATED, LOWER_SATURATED - 3.0])
def test_saturated_cells_are_exactly_what_scipy_gives(z: float) -> None:
    # A cell both of whose ends lie beyond the saturation bound costs no CDF: its mass is
    # the exact 0.0 scipy's two rounded CDF values give there.
    width = 0.5 if z > 0 else -0.5
    lower, upper = sorted([z, z + width])
    assert interval_mass(np.array([lower]), np.array([upper]), 0.0, 1.0)[0] == 0.0
    assert reference_mass(np.array([lower]), np.array([upper]), 0.0, 1.0)[0] == 0.0


def test_broadcasting_as_numpy() -> None:
    edges = np.linspace(-2.0, 2.0, 9)
    got = interval_mass(edges[None, :-1], edges[None, 1:], np.array([[0.1], [0.4]]), np.array([[0.5], [0.0]]))
    assert got.shape == (2, 8)
    np.testing.assert_allclose(got, reference_mass(edges[None, :-1], edges[None, 1:], np.array([[0.1], [0.4]]),
                                                   np.array([[0.5], [0.0]])), atol=4.5e-16)  # fmt: skip
    assert got[1].sum() == 1.0  # the point mass lies in exactly one cell


def test_strip_factors_and_pog_match_the_numpy_form() -> None:
    rng = np.random.default_rng(7)
    n_h, settings = 12, GridSettings()
    strips = GridStrips(col0=np.arange(n_h) * 9 + 40, n_s=35, j0=0, n_d=28,
                        cell_s=settings.cell_s, cell_d=settings.cell_d)  # fmt: skip
    mean = np.zeros((3, 2, n_h, 4))
    mean[..., 0] = strips.col0 * settings.cell_s + rng.uniform(0.0, 17.0, (3, 2, n_h))
    mean[..., 2] = rng.uniform(0.0, 7.0, (3, 2, n_h))
    cov = np.zeros((n_h, 4, 4))
    cov[:, 0, 0] = np.linspace(4e-5, 0.2, n_h)
    cov[:, 2, 2] = np.linspace(1e-6, 0.02, n_h)
    weights = rng.dirichlet([1.0, 1.0], 3)
    prediction = TVPrediction(mean, cov, weights)
    lengths, widths = rng.uniform(4.0, 5.5, 3), rng.uniform(1.7, 2.1, 3)
    f_s, f_d = strip_factors(strips.s_edges(), strips.d_edges(), mean, prediction.std_s, prediction.std_d,
                             lengths, widths)  # fmt: skip
    ref_s, ref_d = _factors(strips, prediction, lengths, widths, "exact")
    # every cell through the elementwise mass: the same bits (the bisection skips no live cell)
    assert np.array_equal(f_s, ref_s) and np.array_equal(f_d, ref_d)
    np.testing.assert_allclose(f_s, ref_s, rtol=0, atol=4.5e-16)
    np.testing.assert_allclose(f_d, ref_d, rtol=0, atol=4.5e-16)
    assert f_s.max() > 0.5 and f_d.max() > 0.5  # the TVs lie in the strips
    pog = probabilistic_grid(strips, prediction, lengths, widths, "exact")
    weighted = ref_s * weights[:, :, None, None]
    want = np.clip(np.einsum("tmhi,tmhj->hij", weighted, ref_d), 0.0, 1.0)
    np.testing.assert_allclose(pog, want, rtol=0, atol=1e-14)


def _worst_case_numpy(strips: GridStrips, boxes, lengths, widths) -> np.ndarray:
    """The batched numpy form of eq. 3.17-3.18 the strips kernel replaced."""
    half_l, half_w = lengths[:, None] / 2, widths[:, None] / 2
    s_lo, s_hi = boxes[..., 0, 0] - half_l, boxes[..., 0, 1] + half_l
    d_lo, d_hi = boxes[..., 1, 0] - half_w, boxes[..., 1, 1] + half_w
    s_edges, d_edges = strips.s_edges(), strips.d_edges()
    hit_s = (s_edges[..., :-1] <= s_hi[..., None]) & (s_edges[..., 1:] >= s_lo[..., None])
    hit_d = (d_edges[:-1] <= d_hi[..., None]) & (d_edges[1:] >= d_lo[..., None])
    return (hit_s[:, :, :, None] & hit_d[:, :, None, :]).any(axis=0)


def test_worst_case_strips_equal_the_numpy_form() -> None:
    from gridmpc_env.grid.worst_case import worst_case_grid

    rng = np.random.default_rng(11)
    settings = GridSettings()
    occupied = 0
    for trial in range(40):
        n_h, n_tv = 13, int(rng.integers(0, 5))
        strips = GridStrips(col0=np.cumsum(rng.integers(0, 12, n_h)) + 100, n_s=int(rng.integers(20, 40)), j0=0,
                            n_d=28, cell_s=settings.cell_s, cell_d=settings.cell_d)  # fmt: skip
        lo_s = strips.col0 * settings.cell_s + rng.uniform(-6.0, 20.0, (n_tv, n_h))
        lo_d = rng.uniform(-1.0, 7.0, (n_tv, n_h))
        boxes = np.stack([np.stack([lo_s, lo_s + rng.uniform(0.0, 4.0, lo_s.shape)], -1),
                          np.stack([lo_d, lo_d + rng.uniform(0.0, 1.5, lo_d.shape)], -1)], axis=-2)  # fmt: skip
        if trial % 3 == 0:  # edges exactly on cell borders: touching counts
            boxes = np.round(boxes / settings.cell_d) * settings.cell_d
        if n_tv and trial % 4 == 1:
            boxes[0, ::2] = np.nan  # a box left out at some steps covers nothing
        lengths, widths = rng.uniform(4.0, 5.5, n_tv), rng.uniform(1.7, 2.1, n_tv)
        got = worst_case_grid(strips, boxes, lengths, widths)
        assert got.dtype == bool and got.shape == (n_h, strips.n_s, strips.n_d)
        assert np.array_equal(got, _worst_case_numpy(strips, boxes, lengths, widths)), trial
        occupied += int(got.sum())
    assert occupied > 1000  # the boxes lie in the strips
