"""The compiled region kernel against the batched numpy form it replaces (its reference):
identical regions, bit for bit, on random grids that exercise every branch (thesis
trapezoids, repaired edges, rectangles, no region) and on the planner's own strips."""

from __future__ import annotations

from collections import Counter

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gridmpc_env.grid import GridSettings, region, region_kernel, window_around
from gridmpc_env.grid.region import admissible_regions, region_strips

from .test_grid_region import _free_ev_positions, _random_grid

L, W = 5.0, 2.0


def _assert_same(occ, grid, ev_s, ev_d, reach, rear_margin=1.0) -> region.Regions:
    compiled = admissible_regions(occ, grid, ev_s, ev_d, L, W, reach, rear_margin, compiled=True)
    reference = admissible_regions(occ, grid, ev_s, ev_d, L, W, reach, rear_margin, compiled=False)
    for name, got, want in zip(region.Regions._fields, compiled, reference, strict=True):
        assert got.shape == want.shape and got.dtype.kind == want.dtype.kind, name
        assert np.array_equal(got, want), (
            f"{name} differs at steps {np.flatnonzero((got != want).reshape(len(got), -1).any(1))}"
        )
    return compiled


def test_kernel_constants_follow_the_numpy_form() -> None:
    assert region_kernel.REPAIR_ROWS == region.REPAIR_ROWS


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    lanes=st.integers(1, 4),
    blobs=st.integers(0, 8),
    speckle=st.sampled_from([0.0, 0.002, 0.02, 0.08]),
    reach=st.floats(3.0, 12.0),
    rear_margin=st.sampled_from([0.0, 1.0, 2.5]),
)
def test_kernel_equals_numpy_on_random_grids(seed, lanes, blobs, speckle, reach, rear_margin) -> None:
    rng = np.random.default_rng(seed)
    window = window_around(40.0, GridSettings(range_back=20.0, range_front=60.0), 3.5 * lanes)
    occ = _random_grid(rng, 6, window, blobs, speckle)
    ev_s, ev_d = _free_ev_positions(rng, occ, window, 6)
    _assert_same(occ, window, ev_s, ev_d, reach, rear_margin)


def _planner_strips(rng, lanes: int, reach_range: tuple[float, float]):
    """(strips, ev_s, ev_d, reach) of 12 steps as the planner builds them on a road of ``lanes``."""
    settings_ = GridSettings()
    n_d = int(np.ceil(3.5 * lanes / settings_.cell_d - 1e-9))
    ev_s = 40.0 + np.cumsum(rng.uniform(3.0, 7.0, 12))
    ev_d = rng.uniform(1.2, 3.5 * lanes - 1.2, 12)
    reach = rng.uniform(*reach_range, 12)
    return region_strips(ev_s, L, reach, 1.0, settings_.cell_s, settings_.cell_d, n_d), ev_s, ev_d, reach


def test_kernel_equals_numpy_on_strips_through_every_branch() -> None:
    """Strips like the planner's (one per step, EV inside), dense enough for repairs and
    rectangles; every kind of region must turn up, so that each branch was compared."""
    rng = np.random.default_rng(7)
    kinds: Counter[str] = Counter()
    for trial in range(300):
        strips, ev_s, ev_d, reach = _planner_strips(rng, 2 + trial % 3, (4.0, 9.0))
        occ = rng.random(strips.shape) < rng.choice([0.01, 0.05, 0.15])
        for h in range(12):  # a TV-sized block somewhere in most steps
            i, j = rng.integers(0, strips.n_s), rng.integers(0, strips.n_d)
            occ[h, i : i + rng.integers(2, 12), j : j + rng.integers(2, 8)] = True
        kinds.update(_assert_same(occ, strips, ev_s, ev_d, reach).kind.tolist())
    assert {"thesis", "rectangle", "none"} <= set(kinds), kinds


def test_kernel_equals_numpy_where_the_band_between_rear_and_front_is_free() -> None:
    """The kernel skips the line tracing of a step whose columns from rear to front hold no
    occupied cell: the same regions, with cells occupied beyond the front column (the strips
    are as wide as their widest step) or none at all."""
    rng = np.random.default_rng(13)
    skipped = 0
    for trial in range(150):
        strips, ev_s, ev_d, reach = _planner_strips(rng, 2 + trial % 3, (2.0, 9.0))
        occ = rng.random(strips.shape) < 0.05
        front = np.floor((ev_s + L / 2 + reach) / strips.cell_s + 1e-9).astype(int) - strips.col0
        for h in range(12):
            if rng.random() < 0.6:
                occ[h, : front[h] + 1] = False  # the band free; what lies beyond stays
                skipped += 1
        _assert_same(occ, strips, ev_s, ev_d, reach)
    assert skipped > 500
