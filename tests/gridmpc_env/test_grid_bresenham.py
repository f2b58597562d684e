"""Bresenham's line algorithm (thesis 3.4.1): textbook cases and the vectorized batch."""

from __future__ import annotations

import numpy as np
import pytest

from gridmpc_env.grid.bresenham import bresenham, bresenham_batch, lines_free


@pytest.mark.parametrize(
    ("end", "cells"),
    [
        ((0, 0), [(0, 0)]),  # degenerate: a single cell
        ((4, 0), [(0, 0), (1, 0), (2, 0), (3, 0), (4, 0)]),  # horizontal
        ((0, -3), [(0, 0), (0, -1), (0, -2), (0, -3)]),  # vertical
        ((3, 3), [(0, 0), (1, 1), (2, 2), (3, 3)]),  # diagonal
        ((5, 2), [(0, 0), (1, 0), (2, 1), (3, 1), (4, 2), (5, 2)]),  # octant 1
        ((2, 5), [(0, 0), (0, 1), (1, 2), (1, 3), (2, 4), (2, 5)]),  # octant 2
        ((-2, 5), [(0, 0), (0, 1), (-1, 2), (-1, 3), (-2, 4), (-2, 5)]),  # octant 3
        ((-5, 2), [(0, 0), (-1, 0), (-2, 1), (-3, 1), (-4, 2), (-5, 2)]),  # octant 4
        ((-5, -2), [(0, 0), (-1, 0), (-2, -1), (-3, -1), (-4, -2), (-5, -2)]),  # octant 5
        ((-2, -5), [(0, 0), (0, -1), (-1, -2), (-1, -3), (-2, -4), (-2, -5)]),  # octant 6
        ((2, -5), [(0, 0), (0, -1), (1, -2), (1, -3), (2, -4), (2, -5)]),  # octant 7
        ((5, -2), [(0, 0), (1, 0), (2, -1), (3, -1), (4, -2), (5, -2)]),  # octant 8
    ],
)
def test_textbook_cases(end, cells) -> None:
    assert bresenham(0, 0, *end).tolist() == [list(c) for c in cells]


def test_lines_are_8_connected_and_end_at_the_end() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        x0, y0, x1, y1 = (int(v) for v in rng.integers(-30, 30, 4))
        cells = bresenham(x0, y0, x1, y1)
        assert cells[0].tolist() == [x0, y0] and cells[-1].tolist() == [x1, y1]
        assert np.abs(np.diff(cells, axis=0)).max(initial=0) <= 1
        assert len(cells) == max(abs(x1 - x0), abs(y1 - y0)) + 1


def test_batch_equals_the_textbook_loop() -> None:
    rng = np.random.default_rng(1)
    starts = rng.integers(-40, 40, (500, 2))
    ends = rng.integers(-40, 40, (500, 2))
    cells, valid = bresenham_batch(starts, ends)
    for k in range(500):
        expected = bresenham(*starts[k], *ends[k])
        assert np.array_equal(cells[k][valid[k]], expected)


def test_lines_free_table_and_general_paths_agree() -> None:
    rng = np.random.default_rng(2)
    free = rng.random((3, 120, 28)) > 0.05
    starts = np.stack([rng.integers(0, 40, 300), rng.integers(0, 28, 300)], -1)
    ends = np.stack([starts[:, 0] + rng.integers(0, 60, 300), rng.integers(0, 28, 300)], -1)
    layer = rng.integers(0, 3, 300)
    fast = lines_free(free, layer, starts, ends)  # offset-table path (rear -> front, short)
    slow = np.array([free[h][tuple(bresenham(*a, *b).T)].all() for h, a, b in zip(layer, starts, ends, strict=False)])
    assert np.array_equal(fast, slow) and 0 < fast.sum() < 300
    back = lines_free(free, layer, ends, starts)  # backwards: the general path
    slow_back = np.array(
        [free[h][tuple(bresenham(*b, *a).T)].all() for h, a, b in zip(layer, starts, ends, strict=False)]
    )
    assert np.array_equal(back, slow_back)
