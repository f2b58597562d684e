"""Localization (eq. 3.1-3.2), windows and strips."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gridmpc_env.grid import GridSettings, GridStrips, localize, window_around


def _eq_3_1(x: float, c: float) -> int:
    """eq. 3.1 and 3.2 typed in literally: c_hat = floor(x) + floor((x - floor(x)) / c) c, index = c_hat / c."""
    c_hat = math.floor(x) + math.floor((x - math.floor(x)) / c) * c
    return round(c_hat / c)


@pytest.mark.parametrize(
    ("s", "d", "cells"),
    [
        (0.0, 0.0, (0, 0)),  # origin
        (0.49, 0.24, (0, 0)),  # just below the first borders
        (0.5, 0.25, (1, 1)),  # on a border: the cell above it
        (10.74, 1.75, (21, 7)),  # a lane centre lies on a row border
        (-0.1, -0.3, (-1, -2)),  # behind / right of the origin: negative, never wrapped
        (199.99, 6.99, (399, 27)),
    ],
)
def test_localization_hand_cases(s: float, d: float, cells: tuple[int, int]) -> None:
    i, j = localize(s, d, GridSettings(cell_s=0.5, cell_d=0.25))
    assert (int(i), int(j)) == cells


@settings(max_examples=200, deadline=None)
@given(
    x=st.floats(min_value=0.0, max_value=500.0, allow_nan=False),
    cell=st.sampled_from([1.0, 0.5, 0.25, 0.2, 0.1]),
)
def test_localization_equals_literal_eq_3_1(x: float, cell: float) -> None:
    i, _ = localize(x, 0.0, GridSettings(cell_s=cell))
    ratio = x / cell
    if abs(ratio - round(ratio)) > 1e-6:  # on a border the literal form's round-off decides
        assert int(i) == _eq_3_1(x, cell)
    assert int(i) * cell <= x + 1e-9 < (int(i) + 1) * cell + 1e-9  # the cell holds x


def test_window_local_cells_flag_points_outside() -> None:
    g = GridSettings()
    w = window_around(100.0, g, 7.0)
    k, m, inside = w.cell_of(np.array([50.0, 49.9, 200.6, 100.0, 100.0]), np.array([0.0, 1.0, 1.0, 7.1, -0.1]), g)
    assert inside.tolist() == [True, False, False, False, False]
    assert k[0] == 0 and k[1] == -1 and m[4] == -1  # negative, not wrapped to the far end


def test_strips_cover_their_columns() -> None:
    strips = GridStrips(np.array([10, 20]), 0, 4, 28, 0.5, 0.25)
    np.testing.assert_allclose(strips.s_edges()[1], [10.0, 10.5, 11.0, 11.5, 12.0])
    assert strips.shape == (2, 4, 28) and strips.d_edges()[-1] == 7.0
