"""Admissible convex regions (thesis 3.4.2): property tests over random grids."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.path import Path

from gridmpc_env.grid import GridSettings, window_around
from gridmpc_env.grid.region import admissible_regions, region_strips

GRID = GridSettings()
L, W = 5.0, 2.0


def _random_grid(rng: np.random.Generator, n_steps: int, window, blobs: int, speckle: float) -> np.ndarray:
    occ = rng.random((n_steps, *window.shape)) < speckle
    se, de = window.s_edges(), window.d_edges()
    for h in range(n_steps):
        for _ in range(blobs):
            s0, d0 = rng.uniform(window.s0, se[-1]), rng.uniform(0, de[-1])
            ls, ld = rng.uniform(1.0, 12.0), rng.uniform(0.5, 3.0)
            occ[h][np.ix_((se[1:] > s0) & (se[:-1] < s0 + ls), (de[1:] > d0) & (de[:-1] < d0 + ld))] = True
    return occ


def _free_ev_positions(rng, occ, window, n_steps):
    s = np.empty(n_steps)
    d = np.empty(n_steps)
    for h in range(n_steps):
        for _ in range(200):
            s[h] = rng.uniform(window.s0 + 10, window.s0 + 60)
            d[h] = rng.uniform(1.0, window.n_d * window.cell_d - 1.0)
            k, m, _ = window.cell_of(s[h], d[h], GRID)
            if not occ[h, k, m]:
                break
    return s, d


@settings(max_examples=120, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    lanes=st.integers(1, 4),
    blobs=st.integers(0, 6),
    speckle=st.sampled_from([0.0, 0.0, 0.002, 0.02]),
    reach=st.floats(3.0, 12.0),
)
def test_region_properties_on_random_grids(seed, lanes, blobs, speckle, reach) -> None:
    rng = np.random.default_rng(seed)
    window = window_around(40.0, GridSettings(range_back=20.0, range_front=60.0), 3.5 * lanes)
    n_steps = 6
    occ = _random_grid(rng, n_steps, window, blobs, speckle)
    ev_s, ev_d = _free_ev_positions(rng, occ, window, n_steps)
    regions = admissible_regions(occ, window, ev_s, ev_d, L, W, reach)
    se, de = window.s_edges(), window.d_edges()
    for h in np.flatnonzero(regions.valid):
        vertices, a, b = regions.vertices[h], regions.a[h], regions.b[h]
        # contains the EV's cell (its centre)
        k, m, _ = window.cell_of(ev_s[h], ev_d[h], GRID)
        centre = np.array([(se[k] + se[k + 1]) / 2, (de[m] + de[m + 1]) / 2])
        assert np.all(a @ centre <= b + 1e-9), regions.kind[h]
        # convex, counter-clockwise
        edges = np.roll(vertices, -1, axis=0) - vertices
        cross = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
        assert np.all(cross >= -1e-12)
        # vertices satisfy every half-space; the two forms classify points alike
        assert np.all(vertices @ a.T <= b + 1e-9)
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        points = rng.uniform(lo - 0.5, hi + 0.5, (400, 2))
        by_halfspaces = np.all(points @ a.T <= b - 1e-6, axis=1)
        by_vertices = Path(vertices).contains_points(points, radius=-1e-9)
        near_edge = np.abs(np.max(points @ a.T - b, axis=1)) < 1e-5
        assert np.array_equal(by_halfspaces[~near_edge], by_vertices[~near_edge])
        # no occupied cell centre inside, nor any part of an occupied cell
        ii, jj = np.nonzero(occ[h])
        centres = np.stack([(se[ii] + se[ii + 1]) / 2, (de[jj] + de[jj + 1]) / 2], axis=-1)
        assert not np.any(np.all(centres @ a.T < b - 1e-9, axis=1)), regions.kind[h]
        inside = points[by_halfspaces & (points[:, 1] > 0) & (points[:, 1] < de[-1])]
        kk, mm, ok = window.cell_of(inside[:, 0], inside[:, 1], GRID)
        assert not occ[h, kk[ok], mm[ok]].any(), regions.kind[h]
    # a region exists whenever the EV's whole footprint sits in a free rectangle
    for h in np.flatnonzero(~regions.valid):
        k0, m0, _ = window.cell_of(ev_s[h] - L / 2, ev_d[h] - W / 2, GRID)
        k1, m1, _ = window.cell_of(ev_s[h] + L / 2, ev_d[h] + W / 2, GRID)
        assert occ[h, k0 : k1 + 1, m0 : m1 + 1].any()


@pytest.mark.parametrize("lanes", [1, 2, 3])
def test_empty_road_spans_the_road_width(lanes: int) -> None:
    width = 3.5 * lanes
    window = window_around(40.0, GRID, width)
    occ = np.zeros((4, *window.shape), dtype=bool)
    regions = admissible_regions(occ, window, np.array([40.0, 46.0, 52.0, 58.0]), np.full(4, 1.75), L, W, 8.0)
    assert regions.valid.all() and set(regions.kind) == {"thesis"}
    assert np.allclose(regions.vertices[:, :, 1].min(axis=1), 0.0)
    assert np.allclose(regions.vertices[:, :, 1].max(axis=1), width)
    # the EV centre may use the whole width minus its half width
    b = regions.centre_b(L / 2, W / 2)
    lateral = -b[:, 0], b[:, 2]  # rows 0 and 2 are the lower and upper edges (normals -d, +d)
    assert np.allclose(lateral[0], 1.0) and np.allclose(lateral[1], width - 1.0)


def test_tv_ahead_in_lane_gives_a_region_towards_the_free_lane() -> None:
    window = window_around(40.0, GRID, 7.0)
    occ = np.zeros((1, *window.shape), dtype=bool)
    se, de = window.s_edges(), window.d_edges()
    occ[0][np.ix_((se[1:] > 50.0) & (se[:-1] < 55.0), (de[1:] > 0.75) & (de[:-1] < 2.75))] = True
    regions = admissible_regions(occ, window, np.array([40.0]), np.array([1.75]), L, W, 10.0)
    assert regions.valid[0] and regions.kind[0] == "thesis"
    front = regions.vertices[0, 1:3]
    assert front[:, 0].min() > 50.0 and front[:, 1].min() >= 2.75  # ahead, the run beside the TV
    (s1, d1), (s2, d2) = regions.vertices[0, 0], regions.vertices[0, 1]
    assert d1 <= 1.0  # m1 holds the EV's rear-right corner cell
    assert d1 + (d2 - d1) * (50.0 - s1) / (s2 - s1) >= 2.75  # the lower edge passes the TV's rear-left corner


def test_blocked_ev_cell_has_no_region() -> None:
    window = window_around(40.0, GRID, 7.0)
    occ = np.zeros((1, *window.shape), dtype=bool)
    k, m, _ = window.cell_of(40.0, 1.75, GRID)
    occ[0, k, m] = True
    regions = admissible_regions(occ, window, np.array([40.0]), np.array([1.75]), L, W, 8.0)
    assert not regions.valid[0] and regions.kind[0] == "none"


def test_strips_give_the_same_regions_as_the_window() -> None:
    rng = np.random.default_rng(3)
    window = window_around(40.0, GRID, 7.0)
    occ = _random_grid(rng, 5, window, 4, 0.0)
    ev_s, ev_d = _free_ev_positions(rng, occ, window, 5)
    full = admissible_regions(occ, window, ev_s, ev_d, L, W, 8.0)
    strips = region_strips(ev_s, L, 8.0, 1.0, GRID.cell_s, GRID.cell_d, window.n_d)
    cols = strips.col0[:, None] - window.i0 + np.arange(strips.n_s)
    local = occ[np.arange(5)[:, None], cols]
    part = admissible_regions(local, strips, ev_s, ev_d, L, W, 8.0)
    assert np.array_equal(full.valid, part.valid)
    np.testing.assert_allclose(full.vertices[full.valid], part.vertices[part.valid])
