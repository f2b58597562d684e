"""Grid geometry: localization (eq. 3.1-3.2) and the detection window around the EV."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from gridmpc_env.grid.settings import GridSettings


def localize(s: float | np.ndarray, d: float | np.ndarray, settings: GridSettings) -> tuple[np.ndarray, np.ndarray]:
    """Global cell indices (i, j) of road-frame points, eq. 3.1-3.2.

    eq. 3.1 splits x into whole metres plus whole cells,
    c_hat = floor(x) + floor((x - floor(x)) / c) c, and eq. 3.2 divides by c. Because a
    metre holds a whole number of cells (checked by GridSettings) this equals
    floor(x / c); the literal form is kept to mirror the thesis. Points on a border
    belong to the cell above it (cells are half-open, [i c, (i + 1) c)). Negative
    coordinates give negative indices: a window decides what lies outside it.
    """
    i = _index(np.asarray(s, dtype=float), settings.cell_s)
    j = _index(np.asarray(d, dtype=float), settings.cell_d)
    return i, j


def _index(x: np.ndarray, cell: float) -> np.ndarray:
    whole = np.floor(x)
    per_metre = round(1.0 / cell)
    # Number of whole cells in the fractional metre; the tiny epsilon guards x - floor(x)
    # against round-off just below a border (e.g. 0.75 / 0.25 = 2.9999999).
    cells = np.floor((x - whole) * per_metre + 1e-9)
    return (whole * per_metre + cells).astype(np.int64)


class GridWindow(NamedTuple):
    """A window of the global grid: cell (k, l) covers s in [s0 + k c_s, s0 + (k+1) c_s)."""

    i0: int
    """Global index of the first column (along s) [-]."""
    j0: int
    """Global index of the first row (along d) [-]."""
    n_s: int
    """Number of cells along s [-]."""
    n_d: int
    """Number of cells along d [-]."""
    cell_s: float
    """Cell length [m]."""
    cell_d: float
    """Cell width [m]."""

    @property
    def s0(self) -> float:
        """s of the first cell's lower edge [m]."""
        return self.i0 * self.cell_s

    @property
    def d0(self) -> float:
        """d of the first cell's lower edge [m]."""
        return self.j0 * self.cell_d

    @property
    def shape(self) -> tuple[int, int]:
        return (self.n_s, self.n_d)

    def s_edges(self) -> np.ndarray:
        """Cell borders along s, shape (n_s + 1,) [m]."""
        return (self.i0 + np.arange(self.n_s + 1)) * self.cell_s

    def d_edges(self) -> np.ndarray:
        """Cell borders along d, shape (n_d + 1,) [m]."""
        return (self.j0 + np.arange(self.n_d + 1)) * self.cell_d

    def cell_of(self, s: float | np.ndarray, d: float | np.ndarray, settings: GridSettings) -> tuple[np.ndarray, ...]:
        """Window-local indices (k, l) of road-frame points and whether they lie inside.

        Points outside the window get inside = False; their indices are not wrapped or
        clipped, so they can never be mistaken for a cell of the window.
        """
        i, j = localize(s, d, settings)
        k, m = i - self.i0, j - self.j0
        inside = (k >= 0) & (k < self.n_s) & (m >= 0) & (m < self.n_d)
        return k, m, inside

    def as_info(self) -> dict[str, float | tuple[int, int]]:
        """The geometry a user needs to map a cell back to the road (env ``info['grid']``)."""
        return {"s0": self.s0, "d0": self.d0, "cell_s": self.cell_s, "cell_d": self.cell_d, "shape": self.shape}


def window_shape(settings: GridSettings, road_width: float) -> tuple[int, int]:
    """Fixed (n_s, n_d) of every detection window on a road of ``road_width`` [m]."""
    n_s = math.ceil((settings.range_back + settings.range_front) / settings.cell_s - 1e-9) + 1
    n_d = math.ceil(road_width / settings.cell_d - 1e-9)
    return n_s, n_d


def window_around(s_ev: float, settings: GridSettings, road_width: float) -> GridWindow:
    """Detection window from s_ev - range_back to s_ev + range_front over the road width.

    The window is aligned to the global grid (its first column is the cell holding
    s_ev - range_back), so a cell's index and borders do not depend on the EV.
    """
    n_s, n_d = window_shape(settings, road_width)
    i0, _ = localize(s_ev - settings.range_back, 0.0, settings)
    return GridWindow(int(i0), 0, n_s, n_d, settings.cell_s, settings.cell_d)


class GridStrips(NamedTuple):
    """One narrow window per prediction step: step h covers the global columns
    col0[h] .. col0[h] + n_s - 1 and rows j0 .. j0 + n_d - 1.

    The planner only needs the cells around the EV's predicted position at each step,
    so it computes grids on strips instead of the whole detection window.
    """

    col0: np.ndarray
    """Global index of each step's first column, shape (H,)."""
    j0: int
    n_s: int
    n_d: int
    cell_s: float
    cell_d: float

    @classmethod
    def of_window(cls, window: GridWindow, steps: int) -> GridStrips:
        """The whole window, repeated for ``steps`` steps."""
        return cls(np.full(steps, window.i0), window.j0, window.n_s, window.n_d, window.cell_s, window.cell_d)

    @property
    def shape(self) -> tuple[int, int, int]:
        return (len(self.col0), self.n_s, self.n_d)

    @property
    def d0(self) -> float:
        return self.j0 * self.cell_d

    def s0(self) -> np.ndarray:
        """s of each step's first column edge, shape (H,) [m]."""
        return self.col0 * self.cell_s

    def s_edges(self) -> np.ndarray:
        """Column borders per step, shape (H, n_s + 1) [m]."""
        return (self.col0[:, None] + np.arange(self.n_s + 1)) * self.cell_s

    def d_edges(self) -> np.ndarray:
        """Row borders, shape (n_d + 1,) [m]."""
        return (self.j0 + np.arange(self.n_d + 1)) * self.cell_d
