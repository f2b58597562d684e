"""The ``occupancy`` observation is a real probability grid (first version, thesis 3.2.1)."""

from __future__ import annotations

import numpy as np
import pytest

from gridmpc_env.grid import GridSettings, localize, window_around


def test_localization_matches_eq_3_1_on_hand_cases() -> None:
    g = GridSettings(cell_s=0.5, cell_d=0.25)
    i, j = localize(np.array([0.0, 0.49, 0.5, 10.74, -0.1]), np.array([0.0, 0.24, 0.25, 1.75, -0.3]), g)
    assert i.tolist() == [0, 0, 1, 21, -1]
    assert j.tolist() == [0, 0, 1, 7, -2]


def test_window_is_aligned_to_the_global_grid() -> None:
    g = GridSettings()
    w = window_around(10.3, g, 7.0)
    assert w.s0 == pytest.approx(-40.0) and w.shape == (301, 28)
    w2 = window_around(10.6, g, 7.0)
    assert w2.s0 == pytest.approx(-39.5)


def test_current_occupancy_covers_the_tv_footprint(make_env) -> None:
    env = make_env("thesis_linear_lk")
    obs, info = env.reset(seed=0)
    grid, geo = obs["occupancy"], info["grid"]
    assert grid.dtype == np.float32 and grid.min() >= 0.0 and grid.max() <= 1.0
    # TV centre (40, 1.75), 5 m x 2 m: cells strictly overlapped by the footprint are 1
    s_centres = geo["s0"] + (np.arange(grid.shape[0]) + 0.5) * geo["cell_s"]
    d_centres = geo["d0"] + (np.arange(grid.shape[1]) + 0.5) * geo["cell_d"]
    inside = (np.abs(s_centres - 40.0)[:, None] < 2.5) & (np.abs(d_centres - 1.75)[None, :] < 1.0)
    assert np.all(grid[inside] == 1.0)
    assert grid.sum() == pytest.approx(inside.sum())  # footprint on cell borders: no partial cells


def test_observation_noise_gives_fractional_probabilities(make_env) -> None:
    env = make_env("thesis_linear_lk", tv_model={"observation_noise": True})
    obs, _ = env.reset(seed=0)
    grid = obs["occupancy"]
    fractional = (grid > 0.01) & (grid < 0.99)
    assert fractional.any() and grid.max() <= 1.0
    # expected number of overlapped cells: (L / c_s + 1) x (W / c_d + 1) for a smeared centre
    assert grid.sum() == pytest.approx((5 / 0.5 + 1) * (2 / 0.25 + 1), rel=0.05)


def test_out_of_range_tvs_are_absent(make_env) -> None:
    env = make_env("thesis_linear_lk", tvs=[{"s": 150.0}])
    obs, _ = env.reset(seed=0)
    assert obs["tvs"][0, 0] == 0.0 and obs["occupancy"].sum() == 0.0
